"""How grains leave a receding free surface: the receding case converged under both closures.

    python postprocess/surface_closure.py [--quick] [--runs runs/surface_closure] [--tables docs/results]
                                          [--out postprocess/figures]

Marching solver, paper transport, cells graded 10 towards the surface, rtol 1e-8 (x is
not the limit: rtol 1e-9 moves h(L) by 5e-6 relative on the r = 2, 29 deg case):

1. the receding case (coupled, r = 1.8, 27 deg, c = 1.5, f_T = 0.3, h0 = 20, linear inlet
   mean 4.5, L = 1000) on a ladder in nxi under ``numerics.surface_closure`` trace and
   zero_flux, plus zero_flux on the independent marcher's grid (surface cells 3x finer)
   and ``model.transport: conservative`` (no flow through the surface);
2. the paper's cases (h0 = 25, linear inlet mean 5, f0 = 0.5, c = 3, L = 40000; r = 1.5, 2,
   2.7 at 29 deg, r = 2 at 25 and 31 deg) on a ladder under both closures;
3. the inner layer under the receding surface at x = 100 of the receding case (cells graded
   1000): the exponent of 1 - f, its amplitude gamma, the outflow fraction phi it implies
   and the one each closure's top cell delivers;
4. probes of the closure function itself (the column equations with another surface trace in
   place of f_N^20): f_N^p for p = 1 .. 80, and traces forced to 0 or 1.

Discretisation errors: from the last three levels of a ladder, the observed order p and
the Richardson estimate of the finest level's error |Q_N - Q_N/2| / (2^p - 1); where the
three levels are not monotone the error is |Q_N - Q_N/2| and no order is given.

Writes into --tables the five tables docs/surface-closure.md includes
(surface_closure_{receding_ladder,limits,converged,inner_layer,probes}.md, each opening with the command,
date and commit that made it) and surface_closure.json (every run's numbers), and into --out
surface_closure.png (the near-surface profiles and the receding-case ladders). Runs are cached as
JSON under --runs (delete it to redo them). About 40 min on one core (--quick: coarser
ladders, a few minutes, written under --runs only: for checking the script).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from chutefem.errors import SolverError
from chutefem.loading import load_case
from chutefem.marching import column as column_equations
from chutefem.marching.problem import build_problem
from chutefem.marching.solve import column_profiles, march
from chutefem.marching.stepper import Marcher, MarchSettings
from chutefem.model.closures import SURFACE_BLOCKING_EXPONENT
from chutefem.provenance import table_note
from chutefem.runs.dispatch import quiet
from chutefem.runs.dispatch import solve as solve_case
from chutefem.runs.summary import summary_of

# what the tables' figures depend on (the marching ladders, inner layer and probes): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/marching", "chutefem/runs/summary.py",
)

# the receding case (a strongly receding binary case, on which an independent marcher was reported to
# converge elsewhere) but its length (the one definition: tests/test_surface_closure.py imports it);
# RECEDING_CASE runs it to L = 1000, the probes on its first 200 d, where the layer thins fastest
RECEDING_OVERRIDES = [
    "material.density_ratio=1.8",
    "chute.theta_deg=27",
    "material.c=1.5",
    "inlet.concentration.value=0.3",
    "inlet.height=20",
    "inlet.velocity.mean=4.5",
]
RECEDING_CASE = RECEDING_OVERRIDES + ["chute.length=1000"]
PAPER = [(1.5, 29.0), (2.0, 29.0), (2.7, 29.0), (2.0, 25.0), (2.0, 31.0)]
CLOSURES = ("trace", "zero_flux")
GRADING = 10.0
RTOL = 1e-8
QUANTITIES = [
    ("h_outlet", "h(L)", ".5f"),
    ("v_avg_outlet", "v_avg(L)", ".5f"),
    ("dycom_outlet", "Delta y_com(L)", ".4f"),
    ("L_flow", "L_flow", ".0f"),
    ("L_seg", "L_seg", ".0f"),
    ("species_flux_outlet_change", "heavy-flux drift", "+.3e"),
]
# as reported: the independent finite-volume marcher (zero flux, upwinded mesh motion,
# surface cells 3x finer), quoted so that the figure can show it beside chutefem's ladders
INDEPENDENT = {"N": [200, 400, 800, 1600, 3200], "h": [17.677, 17.658, 17.644, 17.634, 17.626]}


# -- runs ----------------------------------------------------------------------------


def _key(sets, n, g) -> str:
    """A file name for a run: the last override (closure or transport) readable, the rest hashed."""
    tag = re.sub(r"[^A-Za-z0-9_=]", "", sets[-1].split(".")[-1])
    return f"{tag}_n{n}_g{g:g}_{hashlib.sha1('|'.join(sets).encode()).hexdigest()[:10]}"


def solve(sets: list[str], n: int, g: float, runs: Path) -> dict:
    """summary.json keys of one marching run (cached), plus the Newton and step counts."""
    path = runs / f"{_key(sets, n, g)}.json"
    if path.exists():
        return json.loads(path.read_text())
    case = load_case(None, sets + [f"numerics.nxi={n}", f"numerics.surface_grading={g}", f"numerics.rtol={RTOL}"])
    s = summary_of(solve_case(case, "marching", log=quiet))
    out = {k: s.get(k) for k, _, _ in QUANTITIES} | {
        "nxi": n,
        "grading": g,
        "newton_iterations": s["newton_iterations"],
        "steps": s["mesh"]["steps"],
        "surface_closure": s["surface_closure"],
        "transport": s["transport"],
        "L_seg_reason": s.get("L_seg_reason"),
        "L_flow_reason": s.get("L_flow_reason"),
        "f_min": s["f_min"],
        "f_max": s["f_max"],
    }
    runs.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    print(f"  {path.stem}: h(L) = {out['h_outlet']:.6f}", flush=True)
    return out


def ladder(sets, levels, g, runs) -> list[dict]:
    return [solve(sets, n, g, runs) for n in levels]


def richardson(values) -> tuple[float | None, float | None]:
    """(observed order, error estimate of the last value) from the last three levels (doubling)."""
    v = [x for x in values[-3:] if x is not None]
    if len(v) < 3:
        return None, (abs(v[-1] - v[-2]) if len(v) == 2 else None)
    d1, d2 = v[1] - v[0], v[2] - v[1]
    if d2 == 0.0:
        return None, 0.0
    if d1 * d2 <= 0 or abs(d2) >= abs(d1):
        return None, abs(d2)
    p = math.log2(d1 / d2)
    return p, abs(d2) / (2.0**p - 1.0)


# -- tables --------------------------------------------------------------------------


def _fmt(v, spec):
    return "null" if v is None else format(v, spec)


def ladder_table(rows_by_label: dict[str, list[dict]]) -> str:
    head = (
        "| series | nxi | "
        + " | ".join(lab for _, lab, _ in QUANTITIES if lab not in ("L_flow", "L_seg"))
        + " | Newton its |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    keys = [q for q in QUANTITIES if q[1] not in ("L_flow", "L_seg")]
    for label, rows in rows_by_label.items():
        for i, r in enumerate(rows):
            cells = []
            for k, _, spec in keys:
                cell = _fmt(r[k], spec)
                if i >= 2 and abs(r[k]) > 1e-8:  # (no order for a conserved flux's round-off)
                    p, _ = richardson([rr[k] for rr in rows[: i + 1]])
                    cell += f" ({p:.2f})" if p is not None else ""
                cells.append(cell)
            lines.append(f"| {label} | {r['nxi']} | " + " | ".join(cells) + f" | {r['newton_iterations']} |")
    return "\n".join(lines)


def converged_table(cases: dict[str, dict[str, list[dict]]]) -> str:
    """Finest level per case and closure, each with its error estimate; the closures' gap."""
    head = "| case | closure | nxi | " + " | ".join(lab for _, lab, _ in QUANTITIES) + " |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, by_closure in cases.items():
        for closure, rows in by_closure.items():
            cells = []
            for k, _, spec in QUANTITIES:
                vals = [r[k] for r in rows]
                p, err = richardson(vals)
                cell = _fmt(vals[-1], spec)
                if vals[-1] is None:
                    reason = rows[-1].get(f"{k}_reason")
                    cell = "null" + (" (not reached)" if reason else "")
                elif err is not None:
                    cell += f" ± {err:.1e}"
                cells.append(cell)
            lines.append(f"| {name} | {closure} | {rows[-1]['nxi']} | " + " | ".join(cells) + " |")
        if len(by_closure) == 2:
            a, b = (by_closure[c][-1] for c in CLOSURES)
            gap = [
                (_fmt(abs(a[k] - b[k]), ".1e") if a[k] is not None and b[k] is not None else "")
                for k, _, _ in QUANTITIES
            ]
            lines.append(f"| {name} | gap at nxi {a['nxi']} | | " + " | ".join(gap) + " |")
            ext = [_limit_gap(by_closure, k) for k, _, _ in QUANTITIES]
            lines.append(f"| {name} | gap of the Richardson limits | | " + " | ".join(ext) + " |")
    return "\n".join(lines)


def _limit_gap(by_closure, key) -> str:
    lims = []
    for c in CLOSURES:
        vals = [r[key] for r in by_closure[c]]
        p, err = richardson(vals)
        if vals[-1] is None or err is None:
            return ""
        # not monotone: the last value stands for the limit (its error is the last change)
        lims.append(vals[-1] if p is None else vals[-1] + math.copysign(err, vals[-1] - vals[-2]))
    return f"{abs(lims[0] - lims[1]):.1e}"


def limit(values) -> tuple[float | None, float | None, float | None]:
    """(observed order, Richardson limit, its error estimate) of a ladder, as in converged_table."""
    p, err = richardson(values)
    if err is None:
        return None, None, None
    return p, (values[-1] if p is None else values[-1] + math.copysign(err, values[-1] - values[-2])), err


def limits_table(receding: dict[str, list[dict]]) -> str:
    """The closing figures: per series on the receding case, h(L) and Delta y_com(L) at the finest level,
    the observed order of the last three levels, the Richardson limit and the gap to the trace closure's."""
    keys = [("h_outlet", "h(L)", ".5f"), ("dycom_outlet", "Delta y_com(L)", ".4f")]
    head = (
        "| series | nxi | "
        + " | ".join(f"{lab} finest | order | limit | limit - trace limit" for _, lab, _ in keys)
        + " |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    series = {
        label: {k: [r[k] for r in rows] for k, _, _ in keys} | {"nxi": rows[-1]["nxi"]}
        for label, rows in receding.items()
    }
    series["independent marcher (as reported, not run here)"] = {
        "h_outlet": INDEPENDENT["h"],
        "dycom_outlet": None,
        "nxi": INDEPENDENT["N"][-1],
    }
    ref = {k: limit(series[f"trace, graded {GRADING:g}"][k])[1] for k, _, _ in keys}
    for label, ser in series.items():
        cells = []
        for k, _, spec in keys:
            vals = ser[k]
            if vals is None:
                cells.append("1.93-1.96 (quoted, no ladder) | | |")
                continue
            p, lim, err = limit(vals)
            cells.append(
                f"{_fmt(vals[-1], spec)} | {'' if p is None else f'{p:.2f}'} | "
                f"{_fmt(lim, spec)} ± {err:.1e} | "
                + ("(reference)" if label.startswith("trace") else f"{lim - ref[k]:+.1e}")
            )
        lines.append(f"| {label} | {ser['nxi']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# -- the inner layer -----------------------------------------------------------------


def inner_layer(closure: str, n: int, g: float, x: float, runs: Path) -> dict:
    """Near-surface structure of the receding case at station x (cached).

    1 - f = gamma s^(1/2) + gamma2 s is fitted over the cells between the discrete surface
    sublayer (the top 4 cells) and depth 3e-3 d; A = B/(mu K phi rho), d1 = D/s^(1/2) and
    V = u_N (-h') from the solution's own fields there; phi = 1 - gamma d1 (A + 1/2)/V is
    the outflow fraction that amplitude implies (docs/surface-closure.md, inner layer).
    """
    path = runs / f"inner_{closure}_n{n}_g{g:g}_x{x:g}.json"
    if path.exists():
        return json.loads(path.read_text())
    case = load_case(None, RECEDING_CASE + [f"chute.length={x}", f"numerics.surface_closure={closure}"])
    pb, res = march(case, log=quiet, n=n, grading=g, rtol=RTOL)
    col, laws = pb.column, pb.column.laws
    fields, h = col.split(res.z[-1])
    u, f, m = fields["u"], fields["f"], fields["m"]
    hp = (res.z[-1, -1] - res.z[-2, -1]) / (res.x[-1] - res.x[-2])
    gd, P, rho_f = (a[0] for a in col.faces_of_flow(u[None], laws.rho([f])[None], m[None], np.array([h])))
    s = (1.0 - col.grid.xi) * h
    s_face = (1.0 - col.grid.faces[:-1]) * h
    below = (s < 3e-3) & (np.arange(f.size) < f.size - 4)
    fit = np.linalg.lstsq(np.stack([np.sqrt(s[below]), s[below]], axis=1), 1.0 - f[below], rcond=None)[0]
    faces = s_face < 3e-3
    d1 = float(np.median(laws.diffusivity(gd[faces]) / np.sqrt(s_face[faces])))
    mu = laws.friction(gd[faces], P[faces], rho_f[faces])
    A = float(np.median(laws.exclusion_B(laws.r - 1.0) / (mu * laws.K * laws.phi * rho_f[faces])))
    V = float(u[-1] * -hp)
    fN = float(f[-1])
    out = {
        "closure": closure,
        "nxi": n,
        "grading": g,
        "x": x,
        "cells_fitted": int(below.sum()),
        "exponent": float(np.polyfit(np.log(s[below]), np.log(1.0 - f[below]), 1)[0]),
        "gamma": float(fit[0]),
        "gamma2": float(fit[1]),
        "gamma2_theory": float((A * fit[0] ** 2 - V / d1 * fit[0]) / (1.0 + A)),
        "A": A,
        "d1": d1,
        "V": V,
        "phi_implied": float(1.0 - fit[0] * d1 * (A + 0.5) / V),
        "f_top": [float(v) for v in f[-4:][::-1]],
        "s_top": [float(v) for v in s[-4:][::-1]],
        "phi_closure": fN if closure == "zero_flux" else fN**SURFACE_BLOCKING_EXPONENT,
        "f_at": {str(d): float(np.interp(d, s[::-1], f[::-1])) for d in (0.01, 0.1, 1.0)},
        "profile": {"s": s[-60:].tolist(), "f": f[-60:].tolist()},
    }
    runs.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out))
    return out


def inner_table(rows: list[dict]) -> str:
    head = (
        "| closure | nxi (graded 1000) | top cells f (depth s) | exponent of 1 - f | gamma | gamma2 (theory) | A | "
        "phi implied by gamma | gamma0 (phi = 0) | phi of the top cell | f(s = 0.01 / 0.1 / 1) |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        top = ", ".join(f"{v:.3f}" for v in r["f_top"][:3]) + f" (s from {r['s_top'][0]:.1e})"
        fat = " / ".join(f"{r['f_at'][k]:.4f}" for k in ("0.01", "0.1", "1.0"))
        lines.append(
            f"| {r['closure']} | {r['nxi']} | {top} | {r['exponent']:.3f} | {r['gamma']:.3f} | "
            f"{r['gamma2']:.2f} ({r['gamma2_theory']:.2f}) | {r['A']:.2f} | {r['phi_implied']:.3f} | "
            f"{r['V'] / (r['d1'] * (r['A'] + 0.5)):.3f} | "
            f"{r['phi_closure']:.3f} | {fat} |"
        )
    return "\n".join(lines)


# -- probes of the closure function --------------------------------------------------


@contextlib.contextmanager
def surface_trace(trace_fn):
    """The column equations with another surface trace for the duration (a probe, not a solver option):
    every species' trace t(f_N) becomes ``trace_fn(f_N)``. The column reads its traces from
    marching/column.py's ``surface_traces``; the probe replaces that name there, and restores it."""
    original = column_equations.surface_traces
    column_equations.surface_traces = lambda tops, groups: tuple(trace_fn(t) for t in tops)
    try:
        yield
    finally:
        column_equations.surface_traces = original


def probe(label: str, trace_fn, sets, n, g, runs: Path) -> dict:
    path = runs / f"probe_{label}_{_key(sets, n, g)}.json"
    if path.exists():
        return json.loads(path.read_text())
    case = load_case(None, sets)
    pb = build_problem(case, n=n, grading=g)
    col = pb.column
    try:
        with surface_trace(trace_fn):
            res = Marcher(col, pb.z0, case.chute.length, MarchSettings.of_case(case, dx=None, rtol=RTOL)).run()
    except SolverError as exc:
        out = {"label": label, "nxi": n, "failed": str(exc).split(";")[0]}
    else:
        c = column_profiles(col, res.x, res.z)
        F = col.split(res.z)[0]["f"]
        out = {
            "label": label,
            "nxi": n,
            "h_outlet": float(c.h[-1]),
            "dycom_outlet": float(c.dycom[-1]),
            "f_min": float(F.min()),
            "f_max": float(F.max()),
        }
    runs.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out))
    return out


def probe_table(rows: list[dict]) -> str:
    lines = ["| surface trace | nxi | h(L) | Delta y_com(L) | f min | f max |", "|---|---|---|---|---|---|"]
    for r in rows:
        if "failed" in r:
            lines.append(f"| {r['label']} | {r['nxi']} | no solution: {r['failed']} | | | |")
        else:
            lines.append(
                f"| {r['label']} | {r['nxi']} | {r['h_outlet']:.5f} | {r['dycom_outlet']:.4f} | "
                f"{r['f_min']:.3g} | {r['f_max']:.3g} |"
            )
    return "\n".join(lines)


# -- figure and page ---------------------------------------------------------------


def figure(inner: list[dict], receding: dict[str, list[dict]], path: Path) -> None:
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for r in inner:
        s, f = np.array(r["profile"]["s"]), np.array(r["profile"]["f"])
        ls = "-" if r["closure"] == "trace" else "--"
        ax[0].loglog(
            s, np.clip(1.0 - f, 1e-6, None), ls, marker=".", ms=3, lw=1, label=f"{r['closure']}, nxi {r['nxi']}"
        )
    r0 = next(r for r in inner if r["closure"] == "trace")
    ss = np.logspace(-4, -1, 20)
    ax[0].loglog(ss, r0["gamma"] * np.sqrt(ss), "k:", lw=1.5, label=r"$\gamma\, s^{1/2}$")
    ax[0].set_xlabel("depth below the surface s = h - y  [d]")
    ax[0].set_ylabel("1 - f")
    ax[0].set_title(f"x = {r0['x']:g} d, receding case, cells graded 1000", fontsize=9)
    ax[0].legend(fontsize=7)
    for label, rows in receding.items():
        ax[1].semilogx([r["nxi"] for r in rows], [r["h_outlet"] for r in rows], "o-", ms=4, label=label)
    ax[1].semilogx(INDEPENDENT["N"], INDEPENDENT["h"], "ks--", ms=4, label="independent marcher (as reported, quoted)")
    trace = next(rows for label, rows in receding.items() if label.startswith("trace"))
    vals = [r["h_outlet"] for r in trace]
    p, err = richardson(vals)
    if p is not None:
        ax[1].axhline(
            vals[-1] + math.copysign(err, vals[-1] - vals[-2]),
            color="0.4",
            ls=":",
            lw=1,
            label="Richardson limit of the trace ladder",
        )
    ax[1].set_xlabel("nxi")
    ax[1].set_ylabel("h(L = 1000)")
    ax[1].legend(fontsize=7)
    ax[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="coarse ladders (checks the script, not the physics)")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "surface_closure")
    ap.add_argument("--tables", type=Path, default=ROOT / "docs" / "results")
    ap.add_argument("--out", type=Path, default=HERE / "figures")
    a = ap.parse_args()
    stamp = table_note(sys.argv, ROOT)  # the code measured: the tree as the runs start
    q = a.quick
    receding_levels = [50, 100, 200] if q else [100, 200, 400, 800, 1600]
    paper_levels = [25, 50, 100] if q else [100, 200, 400, 800]
    independent_levels = [100, 200, 400] if q else INDEPENDENT["N"]
    inner_levels = [400] if q else [400, 800, 1600]
    runs = a.runs / ("quick" if q else "full")

    print("receding case")
    receding = {
        f"{c}, graded {GRADING:g}": ladder(RECEDING_CASE + [f"numerics.surface_closure={c}"], receding_levels, GRADING,
                                           runs)
        for c in CLOSURES
    }
    receding["zero_flux, graded 3 (the independent marcher's grid)"] = ladder(
        RECEDING_CASE + ["numerics.surface_closure=zero_flux"], independent_levels, 3.0, runs
    )
    receding[f"conservative transport, graded {GRADING:g}"] = ladder(
        RECEDING_CASE + ["model.transport=conservative"], receding_levels[:-1], GRADING, runs
    )
    print("paper cases")
    cases = {"receding case": {c: receding[f"{c}, graded {GRADING:g}"] for c in CLOSURES}}
    for r, theta in PAPER:
        sets = [f"material.density_ratio={r}", f"chute.theta_deg={theta}", "chute.length=40000"]
        cases[f"r = {r:g}, {theta:g} deg"] = {
            c: ladder(sets + [f"numerics.surface_closure={c}"], paper_levels, GRADING, runs) for c in CLOSURES
        }
    print("inner layer")
    inner = [inner_layer(c, n, 1000.0, 100.0, runs) for c in CLOSURES for n in inner_levels]
    print("probes")
    short = RECEDING_OVERRIDES + ["chute.length=200"]
    probes = [
        probe(f"f_N^{p:g}", (lambda fN, p=p: fN**p), RECEDING_CASE, n, GRADING, runs)
        for p in (1, 5, 20, 80)
        for n in receding_levels[1:4]
    ]
    probes += [
        probe(f"forced {v} (L = 200)", (lambda fN, v=v: np.full_like(fN, float(v))), short, n, GRADING, runs)
        for v in (0, 1)
        for n in receding_levels[:3]
    ]

    tables = {
        "receding_ladder": ladder_table(receding),
        "limits": limits_table(receding),
        "converged": converged_table(cases),
        "inner_layer": inner_table(inner),
        "probes": probe_table(probes),
    }
    tables_dir, figures_dir = (runs, runs) if q else (a.tables, a.out)
    for d in (tables_dir, figures_dir):
        d.mkdir(parents=True, exist_ok=True)
    note = stamp + (
        f" Marching solver, paper transport, rtol {RTOL:g}; cells graded {GRADING:g} unless stated."
    )
    for name, body in tables.items():
        (tables_dir / f"surface_closure_{name}.md").write_text(note + "\n\n" + body + "\n")
    (tables_dir / "surface_closure.json").write_text(
        json.dumps({"receding": receding, "cases": cases, "inner": inner, "probes": probes}, indent=1)
    )
    figure(inner, {k: v for k, v in receding.items() if "conservative" not in k}, figures_dir / "surface_closure.png")
    print("\n\n".join(tables.values()))


if __name__ == "__main__":
    main()
