"""A plain problem holds every law parameter as a fem.Constant: its forms, hence its compiled
kernels, are the same for all parameter values (a sweep in theta or mu_s compiled them anew at
every point while the values were numbers in the forms: ~2.5 s a point on the default case),
and the Constants carry the case's values. A problem built for differentiation holds the asked
parameters as fields and the others as Constants. (A segregation scene's prescribed flow is data
computed from theta, phi, mu(I), a and r: only b and c are coefficients of its forms.)"""

import math

import pytest
from conftest import TINY

from chutefem.loading import load_case

OTHER = ["chute.theta_deg=27.5", "material.solids_fraction=0.6", "material.mu_s=0.38", "material.mu_m=0.75",
         "material.I0=0.4", "material.a=0.01", "material.b=0.05", "material.c=2.5", "material.density_ratio=2.5"]


def _problem(extra=(), parameters=()):
    import dolfinx_solver  # noqa: F401
    from mpi4py import MPI

    from chutefem.fem.problem import ChuteProblem

    case = load_case(None, TINY + list(extra))
    return ChuteProblem.of_case(case, comm=MPI.COMM_SELF, parameters=parameters)


COEFFICIENTS = {"coupled": OTHER, "flow": [o for o in OTHER if not o.startswith("material.density_ratio")],
                "segregation": ["material.b=0.05", "material.c=2.5"]}


@pytest.mark.parametrize("scene", sorted(COEFFICIENTS))
def test_forms_do_not_depend_on_the_parameter_values(scene):
    a, b = _problem([f"scene={scene}"]), _problem([f"scene={scene}", *COEFFICIENTS[scene]])
    try:
        assert a.F_ufl.signature() == b.F_ufl.signature()
        assert a.jacobian_form.ufcx_form.signature == b.jacobian_form.ufcx_form.signature
    finally:
        a.release()
        b.release()


def test_constants_carry_the_case_values_and_follow_update():
    from chutefem.case_model import build_model
    from chutefem.fem.parameters import law_value

    pb = _problem(OTHER, parameters=("material.c",))
    try:
        laws, held = pb.model.laws, pb.coefficients
        assert "c" not in held.constants and "c" in held.fields  # the differentiated one is a field
        assert math.isclose(float(held.constants["theta"].value), math.radians(27.5), rel_tol=1e-15)
        for n, c in held.constants.items():
            assert float(c.value) == law_value(laws, n), n
        pb.update(build_model(load_case(None, TINY + OTHER[:-2] + ["material.c=2.0", OTHER[-1]])))
        assert held.fields.value("c") == 2.0
        assert float(held.constants["b"].value) == 0.05
    finally:
        pb.release()
