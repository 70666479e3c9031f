"""Tangent predictor of the r continuation (fem/predictor.py) against two converged states."""

import dolfinx_solver  # noqa: F401
import pytest
from conftest import CASES, solve_fem

from chutefem.fem import predictor
from chutefem.loading import load_case


@pytest.fixture(scope="module")
def converged():
    case = load_case(CASES / "default.yaml", ["numerics.nx=40", "numerics.nxi=10", "material.density_ratio=2.5"])
    nw, _ = solve_fem(case)
    yield nw
    nw.release()


def test_tangent_matches_a_difference_of_two_converged_states(converged):
    """dx/dr from J t = -dR/dr at r = 2.5 against (x(r + dr) - x(r)) / dr: agreement to O(dr), and the
    predicted start x + dr t is an O(dr^2) start where the last state is an O(dr) one."""
    nw = converged
    pb = nw.problem
    r0, x0 = pb.r, nw.x.copy()
    t = predictor.tangent(nw, x0)
    assert t is not None
    errors, starts = [], []
    for dr in (2e-3, 1e-3):
        start = predictor.predicted_start(nw, x0, t, dr)
        pb.set_r(r0 + dr)
        plain = nw.F.duplicate()
        pb.residual(x0, plain)         # the last state as the start
        ahead = nw.F.duplicate()
        pb.residual(start, ahead)      # the tangent start
        starts.append(ahead.norm() / plain.norm())
        its, reason = nw.solve(start)
        assert reason > 0
        fd = nw.x.copy()
        fd.axpy(-1.0, x0)
        fd.scale(1.0 / dr)
        diff = fd.copy()
        diff.axpy(-1.0, t)
        errors.append(diff.norm() / fd.norm())
        pb.set_r(r0)
        assert nw.solve(x0.copy())[1] > 0
    assert errors[1] < 1e-3                      # the tangent is dx/dr (measured 1.2e-4) ...
    assert errors[1] / errors[0] == pytest.approx(0.5, abs=0.15)  # ... with the difference's O(dr) error
    assert max(starts) < 1e-3                    # residual of the predicted start vs the plain one (3.4e-4)
