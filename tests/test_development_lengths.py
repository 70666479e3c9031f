"""Regression of the paper-level quantities: the development lengths L_flow and L_seg
(docs/model.md, "Derived quantities") from the marching solver, pinned at the values
docs/verification.md publishes.

A published length is a statement about the model, so it holds while the solver's value stays
within the solver's own discretisation error of it. That error is estimated here on every run
(nxi 25 against 50 at order 2: |L_50 - L_25| / 3) and must stay inside the pinned tolerance,
so the tolerance is justified by the run, not chosen to pass. The independent implementation's
reference magnitudes (docs/model.md) are checked too, within their rounding and ours.
"""

from __future__ import annotations

import pytest

from chutefem.loading import load_case
from chutefem.runs.dispatch import quiet, solve
from chutefem.runs.summary import summary_of

# published (docs/verification.md), measured at 26 / 29 / 32 deg, flow scene, L = 10000, nxi 50
L_FLOW = {26.0: 1203.0, 29.0: 1738.0, 32.0: 2926.0}
L_FLOW_REFERENCE = {26.0: 1207.0, 29.0: 1740.0, 32.0: 2929.0}
# nxi-50 error estimates 3.1 / 1.3 / 1.5 d (measured at commit 8f16d34)
L_FLOW_TOL = 5.0
# published, coupled 29 deg, r = 1.5 / 2 / 2.7, L = 40000, nxi 50 graded 30:1 towards the surface
L_SEG = {1.5: 16141.0, 2.0: 11784.0, 2.7: 9057.0}
L_SEG_REFERENCE = {1.5: 16000.0, 2.0: 11900.0, 2.7: 9200.0}
# nxi-50 error estimates 53 / 49 / 44 d (measured at commit 8f16d34; grading 10 instead of 30 moves
# the values by 1 / 11 / 14 d)
L_SEG_TOL = 60.0
REFERENCE_REL = 0.02  # the reference's 100 d rounding, its own resolution and ours


def _length(overrides, key, nxi):
    summary = summary_of(solve(load_case(None, overrides + [f"numerics.nxi={nxi}"]), "marching", log=quiet))
    return summary[key], summary.get(f"{key}_basis")


def _check(published, reference, tol, measure, record):
    l25, _ = measure(25)
    l50, basis = measure(50)
    estimate = abs(l50 - l25) / 3.0  # Richardson at order 2: the error of nxi 50
    record({"L_nxi25": l25, "L_nxi50": l50, "error_estimate": estimate, "basis": basis})
    assert estimate <= tol, (l25, l50, estimate, tol)  # the tolerance is still the discretisation error
    assert abs(l50 - published) <= tol, (l50, published, tol)
    assert abs(l50 / reference - 1.0) <= REFERENCE_REL, (l50, reference)
    return basis


@pytest.mark.parametrize("theta", list(L_FLOW))
def test_flow_development_length(theta, record_property):
    overrides = ["scene=flow", f"chute.theta_deg={theta}", "chute.length=10000"]
    basis = _check(L_FLOW[theta], L_FLOW_REFERENCE[theta], L_FLOW_TOL,
                   lambda nxi: _length(overrides, "L_flow", nxi), lambda v: record_property("L_flow", v))
    assert basis == "Bagnold state of the inlet mass flux"


@pytest.mark.slow
@pytest.mark.parametrize("r", list(L_SEG))
def test_segregation_length_at_29_degrees(r, record_property):
    overrides = ["chute.theta_deg=29", f"material.density_ratio={r}", "chute.length=40000",
                 "numerics.surface_grading=30"]
    basis = _check(L_SEG[r], L_SEG_REFERENCE[r], L_SEG_TOL,
                   lambda nxi: _length(overrides, "L_seg", nxi), lambda v: record_property("L_seg", v))
    assert basis == "run's own saturated value"  # Delta y_com saturates inside the 40000 d chute
