"""Every residual and Jacobian assembles as one form (fem/quadrature.py): the same vector and matrix
as the sum of its integrals grouped by quadrature rule, each group compiled alone, for every scheme
that mixes custom rules; and the FFCx behaviour that makes the zero-weight point necessary."""

import dolfinx_solver  # noqa: F401  (before dolfinx)
import numpy as np
import pytest
import ufl
from conftest import CASES
from dolfinx import fem, mesh
from mpi4py import MPI

from chutefem.fem.jit import compile_form
from chutefem.fem.problem import ChuteProblem
from chutefem.fem.states import naive_guess
from chutefem.loading import load_case
from chutefem.model import quadrature as rules


def by_rule(form) -> list:
    """The integrals of ``form`` grouped by (integral type, subdomain, quadrature metadata)."""
    groups: dict = {}
    for itg in form.integrals():
        md = sorted((k, np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in itg.metadata().items())
        groups.setdefault((itg.integral_type(), str(itg.subdomain_id()), repr(md)), []).append(itg)
    return [ufl.Form(g) for g in groups.values()]


def _vec(forms) -> np.ndarray:
    return sum(fem.assemble_vector(compile_form(f)).array for f in forms)


def _mat(forms):
    return sum(fem.assemble_matrix(compile_form(f)).to_scipy() for f in forms)


CONFIGS = {
    "box": ("default.yaml", ["material.density_ratio=3"]),
    "box galerkin x": ("default.yaml", ["numerics.species_x=galerkin", "material.density_ratio=3"]),
    "box conservative": ("default.yaml", ["model.transport=conservative", "material.density_ratio=3"]),
    "galerkin logit": ("default.yaml", ["numerics.species_scheme=galerkin", "material.density_ratio=3"]),
    "degree 2": ("default.yaml", ["numerics.degree=2", "material.density_ratio=3"]),
    "segregation box": ("segregation.yaml", []),
}


@pytest.mark.parametrize("name", CONFIGS)
def test_one_form_equals_its_rules_assembled_apart(name):
    file, overrides = CONFIGS[name]
    case = load_case(CASES / file, ["numerics.nx=12", "numerics.nxi=6", *overrides])
    pb = ChuteProblem.of_case(case, comm=MPI.COMM_SELF)
    pb.expand(naive_guess(pb))
    # off any symmetric or x-independent state, where a wrong rule could still give the right sum
    rng = np.random.default_rng(1)
    pb.w.x.array[:] *= 1.0 + 0.05 * rng.standard_normal(pb.w.x.array.size)
    pb.w.x.scatter_forward()
    parts = by_rule(pb.F_ufl)
    customs = sum(p.integrals()[0].metadata().get("quadrature_rule") == "custom" for p in parts)
    assert customs >= (3 if name.startswith("box") else 1), f"{name}: {customs} custom rules in {len(parts)} groups"
    J_ufl = ufl.algorithms.expand_derivatives(ufl.derivative(pb.F_ufl, pb.w))
    F_one, F_parts = _vec([pb.F_ufl]), _vec(parts)
    J_one, J_parts = _mat([J_ufl]), _mat(by_rule(J_ufl))
    assert np.abs(F_one - F_parts).max() <= 1e-12 * np.abs(F_parts).max()
    assert abs(J_one - J_parts).max() <= 1e-12 * abs(J_parts).max()
    pb.release()


def test_ffcx_shares_a_one_point_rules_values_with_the_next():
    """Why the zero-weight point: FFCx 0.11 evaluates g at the first one-point rule's point for the
    second as well (the sum in one form is wrong); with chutefem's measures it is right. If this
    test fails on the first assertion, FFCx has fixed it and the ghost point may go."""
    from chutefem.fem.quadrature import measure

    m = mesh.create_unit_square(MPI.COMM_SELF, 4, 4, mesh.CellType.quadrilateral)
    v = ufl.TestFunction(fem.functionspace(m, ("Lagrange", 1)))
    x = ufl.SpatialCoordinate(m)
    g = 1 + x[0] + 3 * x[1] ** 2

    def raw(rule_x, rule_xi):
        pts, wts = rules.tensor(rule_x, rule_xi)
        return ufl.Measure("dx", domain=m, metadata={"quadrature_rule": "custom", "quadrature_points": pts,
                                                     "quadrature_weights": wts})

    a, b = g * v * raw(rules.DOWNSTREAM, rules.MIDPOINT), 2 * g * v * raw(rules.UPSTREAM, rules.MIDPOINT)
    assert np.abs(_vec([a + b]) - _vec([a]) - _vec([b])).max() > 1e-2  # the bug
    a = g * v * measure(m, rules.DOWNSTREAM, rules.MIDPOINT)
    b = 2 * g * v * measure(m, rules.UPSTREAM, rules.MIDPOINT)
    assert np.abs(_vec([a + b]) - _vec([a]) - _vec([b])).max() < 1e-14
