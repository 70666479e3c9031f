"""Regression of the paper-level quantities: the development lengths L_flow and L_seg
(docs/model.md, "Derived quantities") from the marching solver, held at the figures of
docs/results/verification_lengths.md.

A length is a statement about the model, so it is shown with the solver's own discretisation
error: estimated on every run (nxi 25 against 50 at order 2: |L_50 - L_25| / 3) and pinned
with the lengths. The lengths themselves are deterministic figures of the discretisation:
pinned at 0.1 % (1 % of a 16000 d length would be 160 d, three times its error). The
independent implementation's reference magnitudes (docs/model.md) are checked too, within
their rounding and ours.
"""

from __future__ import annotations

import pytest

from chutefem.loading import load_case
from chutefem.runs.dispatch import quiet, solve
from chutefem.runs.summary import summary_of

# the independent implementation's reference magnitudes (docs/model.md; L_seg rounded to 100 d)
L_FLOW_REFERENCE = {26.0: 1207.0, 29.0: 1740.0, 32.0: 2929.0}
L_SEG_REFERENCE = {1.5: 16000.0, 2.0: 11900.0, 2.7: 9200.0}
REFERENCE_REL = 0.02  # the reference's 100 d rounding, its own resolution and ours
LENGTH_PIN = 1e-3


def _length(overrides, key, nxi):
    summary = summary_of(solve(load_case(None, overrides + [f"numerics.nxi={nxi}"]), "marching", log=quiet))
    return summary[key], summary.get(f"{key}_basis")


def _check(name, reference, measure, figures):
    l25, _ = measure(25)
    l50, basis = measure(50)
    figures.pin(f"{name} at nxi 25, 50 [d]", [l25, l50], rel=LENGTH_PIN)
    figures.pin("error estimate of nxi 50, |L_50 - L_25| / 3 [d]", abs(l50 - l25) / 3.0)
    figures.within("L_50 / reference - 1", l50 / reference - 1.0, -REFERENCE_REL, REFERENCE_REL)
    return basis


@pytest.mark.parametrize("theta", list(L_FLOW_REFERENCE))
def test_flow_development_length(theta, figures):
    """L_flow, flow scene, L = 10000, marching nxi 25 and 50: the lengths, their error, the reference's magnitude."""
    overrides = ["scene=flow", f"chute.theta_deg={theta}", "chute.length=10000"]
    basis = _check("L_flow", L_FLOW_REFERENCE[theta], lambda nxi: _length(overrides, "L_flow", nxi), figures)
    assert basis == "Bagnold state of the inlet mass flux"


@pytest.mark.slow
@pytest.mark.parametrize("r", list(L_SEG_REFERENCE))
def test_segregation_length_at_29_degrees(r, figures):
    """L_seg, coupled 29 deg, L = 40000, graded 30, marching nxi 25 and 50: the lengths, their error, the reference's.

    Delta y_com saturates inside the 40000 d chute: the basis is the run's own saturated value
    (grading 10 instead of 30 moves the lengths by 1 / 11 / 14 d)."""
    overrides = ["chute.theta_deg=29", f"material.density_ratio={r}", "chute.length=40000",
                 "numerics.surface_grading=30"]
    basis = _check("L_seg", L_SEG_REFERENCE[r], lambda nxi: _length(overrides, "L_seg", nxi), figures)
    assert basis == "run's own saturated value"
