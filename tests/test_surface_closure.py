"""numerics.surface_closure of the marching solver: trace (default) against zero_flux.

What is shown (docs/surface-closure.md): under a receding surface the two closures put
very different values in their top cells, yet they converge to one solution, and the
zero-flux closure converges to it at order one in nxi; where the surface rises both top
cells are empty and the closures agree. Every test can fail: orders come from log2 of
error ratios, the common limit from Richardson extrapolation of each closure's own ladder.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from conftest import ROOT, central_difference_jacobian, march_profiles

from chutefem.errors import InputError
from chutefem.loading import load_case
from chutefem.marching.jacobian import ColouredJacobian
from chutefem.marching.problem import build_problem
from chutefem.runs.dispatch import quiet, run_case

sys.path.insert(0, str(ROOT / "postprocess"))
from surface_closure import ISSUE_OVERRIDES  # the script's case itself, so that the two cannot drift

# the case of issue #19 on its first 200 d, where the layer thins fastest (h' from -0.025 to -0.003)
RECEDING = ISSUE_OVERRIDES + ["chute.length=200"]
# an inlet faster and thinner than the far field: the layer thickens from 10 to 12.4 d in 200 d
THICKENING = ["chute.theta_deg=25", "inlet.height=10", "inlet.velocity.mean=8", "chute.length=200"]


def _solve(sets, closure, n, rtol=1e-7):
    case = load_case(None, sets + [f"numerics.surface_closure={closure}"])
    pb, res, profiles = march_profiles(case, n=n, grading=10.0, rtol=rtol)
    return pb.column, res, profiles


def _richardson(v):
    """(order, limit) from three values on doubling grids."""
    p = math.log2((v[1] - v[0]) / (v[2] - v[1]))
    return p, v[2] + (v[2] - v[1]) / (2.0**p - 1.0)


@pytest.mark.parametrize("hdot_sign", [-1.0, 1.0])
def test_zero_flux_jacobian_matches_finite_differences(hdot_sign):
    """The upwind switch is taken on Re(h'): complex-step stays exact on both sides of it."""
    case = load_case(None, ["numerics.nxi=9", "numerics.surface_grading=3", "numerics.surface_closure=zero_flux"])
    pb = build_problem(case)
    col = pb.column
    rng = np.random.default_rng(2)
    z = pb.z0 * (1 + 0.01 * rng.standard_normal(pb.z0.size))
    z[-1] = pb.z0[-1]
    a0 = 0.7
    hist = -a0 * col.transported(pb.z0)
    hist[col.size - 1] += hdot_sign * 0.05  # h' = a0 h + hist_h = +-0.05: receding or rising
    J, _ = ColouredJacobian(col)(z, a0, hist)
    Jfd = central_difference_jacobian(col, z, a0, hist)
    assert np.abs(J.toarray() - Jfd).max() <= 1e-7 * np.abs(Jfd).max()


def test_zero_flux_converges_at_order_one_to_the_limit_of_the_trace_closure():
    """Receding layer, nxi 100, 200, 400 graded 10: h(L) of zero_flux converges at order 1.

    Why order 1: at a receding surface the converged profile tends to f = 1 like
    1 - f ~ (h - y)^(1/2) (heavy grains packed at the surface), and only a fraction phi of
    the heavy grains that reach it leave. The zero-flux closure exports the top cell's own
    value, so its top cells form a discrete sublayer, about three cells thick, in which f
    drops to phi ~ 0.1 instead of staying near 1: a heavy-content deficit of O(1) per cell
    of width O(1/nxi), first order in h through the mass-flux constraint. The trace closure
    (f_N^20 = phi) needs only its top cell at f_N ~ 0.89, a ~10x smaller deficit: order
    1.4-1.6 on this range. Each closure's Richardson limit is then the same to a small
    fraction of their gap at nxi 400; the issue's claim (limits 0.5 % apart) would fail it.
    Beneath the sublayer, at a fixed depth, the two closures' profiles agree.
    """
    levels = (100, 200, 400)
    runs = {c: [_solve(RECEDING, c, n) for n in levels] for c in ("trace", "zero_flux")}
    h = {c: [r[2].h[-1] for r in rs] for c, rs in runs.items()}
    p_zf, lim_zf = _richardson(h["zero_flux"])
    p_tr, lim_tr = _richardson(h["trace"])
    assert 0.8 < p_zf < 1.2, (p_zf, h)
    assert p_tr > 1.2, (p_tr, h)
    gap = abs(h["zero_flux"][-1] - h["trace"][-1])
    assert abs(lim_zf - lim_tr) < 0.1 * gap, (lim_zf, lim_tr, gap)
    # at x = 100 (h' = -0.006) the top cells differ by O(1); 0.1 d below the surface the profiles agree
    tops, below = [], []
    for c in ("trace", "zero_flux"):
        col, res, ints = runs[c][-1]
        k = np.argmin(np.abs(res.x - 100.0))
        f = col.split(res.z[k])[0]["f"]
        s = (1.0 - col.grid.xi) * ints.h[k]
        tops.append(f[-1])
        below.append(np.interp(0.1, s[::-1], f[::-1]))
    assert tops[0] - tops[1] > 0.5, tops
    assert abs(below[0] - below[1]) < 0.01, below


def test_closures_agree_on_a_thickening_layer():
    """Where the surface rises it is an inflow boundary for the transport, light grains enter
    and the continuum surface value is 0 (f ~ (h - y)^A under zero flux): both closures'
    top cells are empty (f_N < 1e-5 past x = 50), so their surface values f_N^20
    and f_N both vanish. What separates them is the interior form of the mesh motion
    (conservative donor cell against non-conservative upwind), a first-order difference:
    the gap in h halves, roughly, per doubling of nxi and is below 4e-4 at nxi 200.
    """
    gaps = []
    for n in (50, 100, 200):
        tr, zf = _solve(THICKENING, "trace", n), _solve(THICKENING, "zero_flux", n)
        for col, res, ints in (tr, zf):
            assert (np.diff(ints.h) > 0).all()  # the premise: h' > 0 at every station
            later = res.x > 50.0
            assert col.split(res.z[later])[0]["f"][:, -1].max() < 1e-5
        gaps.append(abs(tr[2].h[-1] - zf[2].h[-1]) / tr[2].h[-1])
    assert gaps[0] / gaps[1] > 1.5 and gaps[1] / gaps[2] > 1.5, gaps
    assert gaps[-1] < 4e-4, gaps


# -- the option as a user meets it -----------------------------------------------------


def test_summary_reports_the_closure(tmp_path):
    short = ["chute.length=20", "numerics.nxi=8"]
    for sets, expected in (
        (["numerics.surface_closure=zero_flux"], "zero_flux"),
        ([], "trace"),
        (["model.transport=conservative"], None),
    ):
        out = run_case(load_case(None, short + sets), "marching", tmp_path / str(expected), force=True, log=quiet)
        assert json.loads((out / "summary.json").read_text())["surface_closure"] == expected


@pytest.mark.parametrize("method", ["fem", "baseline"])
def test_other_methods_refuse_zero_flux(method, tmp_path):
    case = load_case(None, ["numerics.surface_closure=zero_flux"])
    with pytest.raises(InputError, match=r"numerics.surface_closure = 'zero_flux' is not available with --method"):
        run_case(case, method, tmp_path / "run", force=True, log=quiet)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("sets", [["model.transport=conservative"], ["scene=segregation"], ["scene=flow"]])
def test_schema_refuses_zero_flux_where_nothing_crosses_the_surface(sets):
    with pytest.raises(InputError, match="numerics.surface_closure = zero_flux only applies to scene coupled"):
        load_case(None, sets + ["numerics.surface_closure=zero_flux"])
