"""The receding free surface of the paper's model (issue #3, item 5): convergence in nxi.

Under a thinning layer (h' < 0) the paper's transport carries heavy grains up to xi = 1,
where S ~ 1/P is infinite: a packed heavy layer thinner than any cell forms on top of a
depleted one, and the mass-flux constraint turns any error in the heavy content of that
fastest layer into an h error. The box scheme (fem/box.py, the default) must converge
there faster than first order; the logit Galerkin form is kept as a numerics option and
measured, not asserted (docs/accuracy-and-cost.md: below order 1).

Reference: the marching solver (an independent finite-volume discretisation with its own
surface closure) at nxi 400 graded 10, rtol 1e-8 (its own h error ~1e-5 here).

Measured at commit 8f16d34: max h error over the stations 4.54e-4 / 2.01e-4 / 6.74e-5 at nxi =
50 / 100 / 200, orders 1.17 and 1.58. Below the theory of the interior (2): the packed heavy
sublayer at the receding surface is thinner than a cell on these meshes, so the order is still
rising. The box scheme is being changed (issue #14): the errors are bounded 5 % above today's,
the orders from below (each above 1, their mean above 1.2).
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
from conftest import solve_fem

from chutefem.fem.diagnostics import f_range, heights
from chutefem.loading import load_case

STATIONS = np.array([100.0, 250.0, 500.0, 1000.0])  # 0.1 L .. L, as chutefem compare
H_ERROR_BOUND = {50: 4.77e-4, 100: 2.12e-4, 200: 7.1e-5}
MESH = ["numerics.nx=125", "numerics.surface_grading=10", "numerics.inlet_grading=10"]


def _h_at_stations(x, h):
    return np.interp(STATIONS, x, h)


@pytest.mark.slow
def test_box_scheme_converges_in_nxi_under_a_receding_surface(fine_marching_reference, record_property):
    _, _, ci = fine_marching_reference
    h_ref = _h_at_stations(ci.x, ci.h)
    errors = {}
    for nxi in (50, 100, 200):
        case = load_case(None, MESH + [f"numerics.nxi={nxi}"])
        assert case.species_scheme == "box"
        pb, _ = solve_fem(case)
        lo, hi = f_range(pb.problem, pb.x)
        assert -1e-6 <= lo and hi <= 1.0 + 1e-6
        h = heights(pb.problem, pb.x)
        errors[nxi] = float(np.max(np.abs(_h_at_stations(pb.problem.red.xcol, h) / h_ref - 1.0)))
    orders = [float(np.log2(errors[a] / errors[b])) for a, b in ((50, 100), (100, 200))]
    record_property("h_error_max_over_stations", errors)
    record_property("orders", orders)
    # issue #3: the finite-volume marcher of the feasibility study converged at 0.45-1 here
    assert min(orders) > 1.0 and np.mean(orders) > 1.2, (errors, orders)
    assert all(errors[n] <= bound for n, bound in H_ERROR_BOUND.items()), errors
