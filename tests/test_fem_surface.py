"""The receding free surface of the paper's model: the FEM's convergence in nxi there.

Under a thinning layer (h' < 0) the paper's transport carries heavy grains up to xi = 1,
where S ~ 1/P is infinite: a packed heavy layer thinner than any cell forms on top of a
depleted one, and the mass-flux constraint turns any error in the heavy content of that
fastest layer into an h error. The box scheme (fem/box.py, the default) converges there
faster than first order, though below the interior's 2 on these meshes (the packed sublayer
is thinner than a cell, so the order still rises); the logit Galerkin form is kept as a
numerics option and measured in docs/accuracy-and-cost.md, not here.

Reference: the marching solver (an independent finite-volume discretisation with its own
surface closure) at nxi 400 graded 10, rtol 1e-8 (conftest.fine_marching_reference; its own
h error ~1e-5 here). The errors are deterministic discretisation errors: pinned.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
from conftest import solve_fem

from chutefem.fem.diagnostics import f_range, heights
from chutefem.loading import load_case

STATIONS = np.array([100.0, 250.0, 500.0, 1000.0])  # 0.1 L .. L, as chutefem compare
MESH = ["numerics.nx=125", "numerics.surface_grading=10", "numerics.inlet_grading=10"]


@pytest.mark.slow
def test_box_scheme_converges_in_nxi_under_a_receding_surface(fine_marching_reference, figures):
    """FEM box scheme under the receding surface, default case, 125 x nxi graded 10/10, against marching nxi 400
    graded 10.

    The max relative h error over the stations 0.1 L .. L at nxi = 50, 100, 200 (pinned), its
    order from 50 to 100 above 1 (the finite-volume marcher of the feasibility study converged at
    0.45-1 here). At nxi = 200 the error nears the reference's own (~1e-5), so the last ratio is
    not an order of the FEM."""
    ref = fine_marching_reference[2]  # its column profiles
    h_ref = np.interp(STATIONS, ref.x, ref.h)
    errors = []
    for nxi in (50, 100, 200):
        case = load_case(None, MESH + [f"numerics.nxi={nxi}"])
        assert case.species_scheme == "box"
        nw, _ = solve_fem(case)
        lo, hi = f_range(nw.problem, nw.x)
        assert 0.0 <= lo and hi <= 1.0
        h = heights(nw.problem, nw.x)
        errors.append(float(np.max(np.abs(np.interp(STATIONS, nw.problem.red.xcol, h) / h_ref - 1.0))))
    figures.pin("max relative h error, nxi = 50 / 100 / 200", errors)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    figures.above("order 50-100", orders[0], 1.1)
    figures.note("ratio 100-200 as an order", orders[1], "the reference's own error enters")
