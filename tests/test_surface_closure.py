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
from surface_closure import RECEDING_OVERRIDES, probe  # the script's case and probes, so that the two cannot drift

# the receding case (postprocess/surface_closure.py) on its first 200 d, where the layer thins fastest
# (h' from -0.025 to -0.003)
RECEDING = RECEDING_OVERRIDES + ["chute.length=200"]
# an inlet faster and thinner than the far field: the layer thickens from 10 to 12.4 d in 200 d
THICKENING = ["chute.theta_deg=25", "inlet.height=10", "inlet.velocity.mean=8", "chute.length=200"]


LEVELS = (100, 200, 400)


def _solve(sets, closure, n, rtol=1e-7):
    pb, res, profiles = march_profiles(load_case(None, sets + [f"numerics.surface_closure={closure}"]), n=n,
                                       grading=10.0, rtol=rtol)
    return pb.column, res, profiles


@pytest.fixture(scope="module")
def receding():
    """Both closures on the receding 200 d stretch at nxi 100, 200, 400 graded 10: {closure: [runs]}."""
    return {c: [_solve(RECEDING, c, n) for n in LEVELS] for c in ("trace", "zero_flux")}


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


@pytest.mark.slow
def test_zero_flux_converges_at_order_one_to_the_limit_of_the_trace_closure(receding, figures):
    """Receding layer (the receding case on its first 200 d), nxi 100, 200, 400 graded 10: both closures converge to
    one limit.

    At a receding surface the converged profile tends to f = 1 like 1 - f ~ (h - y)^(1/2)
    (heavy grains packed at the surface), and only a fraction phi of the heavy grains that
    reach it leave. The zero-flux closure exports the top cell's own value, so its top cells
    form a discrete sublayer, about three cells thick, in which f drops to phi ~ 0.1 instead of
    staying near 1: a heavy-content deficit of O(1) per cell of width O(1/nxi), first order in
    h through the mass-flux constraint. The trace closure (f_N^20 = phi) needs only its top
    cell at f_N ~ 0.89, a ~10x smaller deficit: a higher order on this range. The two
    Richardson limits then agree to a small fraction of the closures' gap at nxi 400 (the
    reported claim, limits 0.5 % apart, would fail it). At x = 100 (h' = -0.006) the top cells
    differ by O(1), yet 0.1 d below the surface the profiles agree. Every figure is a
    deterministic discretisation figure: pinned."""
    h = {c: [r[2].h[-1] for r in rs] for c, rs in receding.items()}
    p_zf, lim_zf = _richardson(h["zero_flux"])
    p_tr, lim_tr = _richardson(h["trace"])
    figures.pin("h(L): trace, nxi = 100 / 200 / 400", h["trace"])
    figures.pin("h(L): zero_flux, nxi = 100 / 200 / 400", h["zero_flux"])
    figures.pin("observed order of h(L): trace, zero_flux", [p_tr, p_zf])
    gap = abs(h["zero_flux"][-1] - h["trace"][-1])
    figures.pin("gap of the closures at nxi 400, gap of their Richardson limits", [gap, abs(lim_zf - lim_tr)])
    tops, below = [], []
    for c in ("trace", "zero_flux"):
        col, res, ints = receding[c][-1]
        k = np.argmin(np.abs(res.x - 100.0))
        f = col.split(res.z[k])[0]["f"]
        s = (1.0 - col.grid.xi) * ints.h[k]
        tops.append(f[-1])
        below.append(np.interp(0.1, s[::-1], f[::-1]))
    figures.pin("x = 100, nxi 400: top cell f, trace / zero_flux", tops)
    figures.pin("x = 100, nxi 400: f 0.1 d below the surface, trace - zero_flux", below[0] - below[1])


# the closure function probed (postprocess/surface_closure.py's probe: the column equations with another
# surface trace t(f_N)), on the receding stretch
PROBES = {"f_N^1": lambda fN: fN, "f_N^5": lambda fN: fN**5, "f_N^80": lambda fN: fN**80}
PROBE_TRACE = 1e-7  # the two march tolerances differ (rtol 1e-8 in the probe, 1e-7 here)


@pytest.mark.slow
def test_traces_f_n_to_the_p_converge_towards_one_limit(receding, tmp_path, figures):
    """The traces f_N^p, p = 1, 5, 20, 80, on the receding stretch (nxi 100, 200): their span in h(L) halves with nxi.

    Every closure whose top cell can deliver every outflow fraction (t maps [0, 1] onto
    [0, 1]) converges to the same limit: the span of the four h(L) halves, roughly, with each
    doubling (set by p = 1, the slowest). p = 20 is the default closure itself: the probe
    reproduces it."""
    levels = LEVELS[:2]
    h = {label: [probe(label, t, RECEDING, n, 10.0, tmp_path)["h_outlet"] for n in levels]
         for label, t in PROBES.items()}
    h["f_N^20"] = [r[2].h[-1] for r in receding["trace"][:2]]
    trace20 = probe("f_N^20", lambda fN: fN**20, RECEDING, levels[0], 10.0, tmp_path)["h_outlet"]
    figures.below("probe f_N^20 against the trace closure, nxi = 100 (relative; rtol 1e-8 against 1e-7)",
                  abs(trace20 / h["f_N^20"][0] - 1), PROBE_TRACE)
    spans = [max(v[i] for v in h.values()) - min(v[i] for v in h.values()) for i in range(len(levels))]
    figures.pin("span of h(L) over p = 1, 5, 20, 80; nxi = 100 / 200", spans)
    figures.pin("ratio of the spans", spans[0] / spans[1])


@pytest.mark.slow
def test_forced_traces_have_no_bounded_or_no_positive_solution(tmp_path, figures):
    """Traces that fix the outflow: forced to 0 (phi = 0) f grows without bound with nxi; forced to 1 f falls below 0.

    On the receding stretch at nxi 50, 100, 200: f_max nearly doubles with each halving of the
    cells under the trace 0, as if a fixed amount of heavy grains piled up at the surface;
    under the trace 1 the top cells drain to the same negative f_min at every nxi."""
    levels = (50, 100, 200)
    zero = [probe("forced 0", lambda fN: np.zeros_like(fN), RECEDING, n, 10.0, tmp_path) for n in levels]
    one = [probe("forced 1", lambda fN: np.ones_like(fN), RECEDING, n, 10.0, tmp_path) for n in levels]
    figures.pin("forced 0: f_max, nxi = 50 / 100 / 200", [r["f_max"] for r in zero])
    figures.within("forced 0: growth of f_max per halving", [zero[i + 1]["f_max"] / zero[i]["f_max"] for i in (0, 1)],
                   1.6, 2.0, "in [1.6, 2]: nearly doubling")
    figures.pin("forced 1: f_min, nxi = 50 / 100 / 200", [r["f_min"] for r in one])


@pytest.mark.slow
def test_conservative_transport_converges_at_order_two_on_the_receding_case(figures):
    """Conservative transport on the receding case (L = 1000), nxi 100, 200, 400 graded 10: order 2 to its own limit.

    Nothing crosses the surface (W(1) = 0), so there is no closure: the heavy flux is conserved
    to the marching solver's Newton tolerance, and h(L) converges at order 2 to a limit about
    2 % above the paper transport's (the paper's simplification, not the closure, moves h)."""
    runs = [_conservative(n) for n in LEVELS]
    h = [r.h[-1] for r in runs]
    p, lim = _richardson(h)
    figures.order("observed order of h(L)", p, 2.0)
    figures.pin("h(L), nxi = 100 / 200 / 400; Richardson limit", [*h, lim])
    figures.below("heavy flux at every station, nxi = 400 (relative; Newton)",
                  np.abs(runs[-1].q_H / runs[-1].q_H[0] - 1).max(), CONSERVATIVE_HEAVY)


CONSERVATIVE_HEAVY = 1.2e-13  # measured 8.6e-14 (Newton at each station, rtol 1e-8): within 1.5x of it


def _conservative(n):
    """The receding case with the conservative transport (no closure), marching, rtol 1e-8: its column profiles."""
    case = load_case(None, RECEDING_OVERRIDES + ["chute.length=1000", "model.transport=conservative"])
    return march_profiles(case, n=n, grading=10.0, rtol=1e-8)[2]


def test_closures_agree_on_a_thickening_layer(figures):
    """A thickening layer (the surface an inflow boundary): both closures' top cells are empty and their gap falls at
    first order.

    Where the surface rises, light grains enter and the continuum surface value is 0
    (f ~ (h - y)^A under zero flux): both top cells are empty (f_N < 1e-5 past x = 50), so
    their surface values f_N^20 and f_N both vanish. What separates them is the interior form
    of the mesh motion (conservative donor cell against non-conservative upwind), a
    first-order difference: the relative gap in h(L) halves, roughly, per doubling of nxi."""
    gaps, tops = [], []
    for n in (50, 100, 200):
        tr, zf = _solve(THICKENING, "trace", n), _solve(THICKENING, "zero_flux", n)
        for col, res, ints in (tr, zf):
            assert (np.diff(ints.h) > 0).all()  # the premise: h' > 0 at every station
            later = res.x > 50.0
            tops.append(col.split(res.z[later])[0]["f"][:, -1].max())
        gaps.append(abs(tr[2].h[-1] - zf[2].h[-1]) / tr[2].h[-1])
    figures.pin("max top-cell f past x = 50: trace, zero_flux at nxi 50, 100, 200", tops)
    figures.pin("relative gap in h(L), nxi = 50 / 100 / 200", gaps)


# -- the option as a user meets it -----------------------------------------------------


@pytest.mark.parametrize("method,sets,expected", [
    ("marching", ["numerics.surface_closure=zero_flux"], "zero_flux"),
    ("marching", [], "trace"),
    ("marching", ["model.transport=conservative"], None),
    ("fem", [], "trace"),
    ("fem", ["numerics.species_scheme=galerkin"], "nodal"),
    ("fem", ["model.transport=conservative"], None),
    ("baseline", [], "extrapolation"),
], ids=["marching_zero_flux", "marching_trace", "marching_conservative", "fem_box", "fem_galerkin",
        "fem_conservative", "baseline"])
def test_summary_reports_the_closure(tmp_path, method, sets, expected):
    """summary.json names the surface closure a coupled paper-transport run used (None where nothing crosses)."""
    short = ["chute.length=20", "numerics.nxi=8", "numerics.nx=10"]
    out = run_case(load_case(None, short + sets), method, tmp_path / "run", force=True, log=quiet)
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
