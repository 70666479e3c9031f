"""The finest mesh first, from the marching start (fem/strategy.py, Strategy.direct), and the lagged Newton
steps on forward differences of the residual (fem/newton.py): the same solution as the mesh
sequencing and as the assembled Jacobian."""

import dolfinx_solver  # noqa: F401
import numpy as np
import pytest
from conftest import solve_fem
from petsc4py import PETSc

from chutefem.case_model import build_model
from chutefem.fem import strategy
from chutefem.fem.diagnostics import heights
from chutefem.fem.operator import Mode


def heights_of(nw):
    return heights(nw.problem, nw.x)


@pytest.fixture(scope="module")
def direct(two_level_case):
    return solve_fem(two_level_case)


def test_a_two_level_coupled_case_is_solved_on_its_finest_mesh_alone(two_level_case, direct):
    nw, report = direct
    plan = strategy.Strategy(two_level_case, build_model(two_level_case), nw.problem.comm)
    assert len(strategy.sequencing_levels(plan.target)) == 2
    assert plan.direct_first()
    assert [(s["kind"], s["mesh"], s["converged"]) for s in report.stages] == [("marching", "160x60", True)]


def test_the_direct_path_and_the_sequencing_reach_the_same_solution(two_level_case, direct, monkeypatch):
    """Newton's solution does not depend on the path: h and every unknown agree to its tolerance."""
    monkeypatch.setattr(strategy.Strategy, "direct_first", lambda self: False)
    seq, report = solve_fem(two_level_case)
    assert [s["kind"] for s in report.stages] == ["marching", "sequencing"]
    a, b = direct[0].x.getArray(), seq.x.getArray()
    assert np.max(np.abs(a - b)) < 1e-8
    assert np.max(np.abs(heights_of(direct[0]) - heights_of(seq))) < 1e-9
    seq.release()


def test_a_direct_start_that_does_not_converge_hands_over_to_the_sequencing(two_level_case, direct, monkeypatch):
    monkeypatch.setattr(strategy, "DIRECT_MAX_IT", 1)  # one Newton step cannot converge from the start
    nw, report = solve_fem(two_level_case)
    kinds = [(s["kind"], s["converged"]) for s in report.stages]
    assert kinds == [("marching", False), ("marching", True), ("sequencing", True)]
    assert np.max(np.abs(heights_of(direct[0]) - heights_of(nw))) < 1e-9
    nw.release()


def test_the_difference_operator_is_the_reduced_jacobian(direct):
    """The lagged steps' J_r v by forward differences of F_r against the assembled T^T J T v
    (Dirichlet rows: v), at the converged state, for a smooth and a rough direction; v = 0 on the
    Dirichlet unknowns, as every GMRES direction of a Newton step (its right-hand side F_r is 0
    there and J_r's rows there are the identity), which the differences leave unperturbed."""
    nw = direct[0]
    pb, op = nw.problem, nw.operator
    x = nw.x.copy()
    F = nw.F.duplicate()
    pb.residual(x, F)
    nw.assemble_jacobian(x)
    rng = np.random.default_rng(1)
    for v_of in (lambda n: np.sin(np.linspace(0.0, 7.0, n)), lambda n: rng.standard_normal(n)):
        v = x.duplicate()
        va = v.getArray()
        va[:] = v_of(v.getLocalSize())
        va[pb.bc_idx] = 0.0
        del va
        exact, fd = x.duplicate(), x.duplicate()
        op.set_mode(Mode.ASSEMBLED)
        op.mult(None, v, exact)
        op.set_mode(Mode.DIFFERENCES, x, F)
        try:
            op.mult(None, v, fd)
        finally:
            op.set_mode(Mode.ASSEMBLED)
        fd.axpy(-1.0, exact)
        assert fd.norm(PETSc.NormType.INFINITY) < 1e-6 * exact.norm(PETSc.NormType.INFINITY)  # 1.6e-7 measured
    pb.expand(nw.x)


def test_the_finest_level_needed_one_factorisation(direct):
    """The marching start on 160 x 60: the first LU serves every later (lagged) step."""
    nw = direct[0]
    assert nw.stats.factorisations == 1 and nw.stats.difference_residuals > 0
    ksp = nw.snes.getKSP()
    assert ksp.getTolerances()[0] == float(nw.options["ksp_rtol"])
