"""Calibrate the two constants the paper does not give: drag coefficient c and stress anisotropy a.

    python postprocess/calibrate.py [--a 0,0.2,0.4] [--c 0.1,0.15,...] [--jobs 2] [--out DIR]
    python postprocess/calibrate.py --table-only          # re-tabulate what has been run

THIS IS A CALIBRATION, NOT A CHANGE OF THE DEFAULTS. The package defaults (docs/model.md:
c = 3, Stokes drag; a = 0) stay as they are; this script only runs cases with
``--set material.a=... --set material.c=...`` and measures how well each (a, c) pair
reproduces the paper's quantitative statements, all at the paper's idealised inlet
(h0 = 25, linear velocity with mean 5, well mixed f):

  S1  Delta y_com reaches 95 % of its saturated value (L_seg of summary.json) near
      2000 d for r = 1.5 and near 1000 d for r = 2.7 (theta = 29 deg, f_T = 0.5).
  S2  On the prescribed uniform-shear flow (shear rate 0.4, theta = 29 deg, r = 2,
      f_T = 0.5) the f = 0.8 contour first appears near x = 250 d (5 % basal slip)
      and 500 d (30 % slip); measured with make_figures.first_x_reaching.
  S3  L_seg >> L_flow at low r and low theta; comparable at 31 deg (r = 2).
      L_flow is the monodisperse development length at the same theta and a (the
      paper's star symbols). Made quantitative as (choices of this calibration):
        S3a  R31  = L_seg(r = 2, 31 deg) / L_flow(31 deg) in [1/2, 2]   ("comparable")
        S3b  R1.1 = L_seg(r = 1.1, 29 deg) / L_flow(29 deg) >= 5       ("much longer", low r)
        S3c  R25  = L_seg(r = 2, 25 deg) / L_flow(25 deg) >= 5         ("much longer", low theta)
      each contributing (ln of the factor by which the ratio lies outside its band)^2.

Misfit: E12 = sum over the four S1/S2 distances of ln(model / paper)^2; E3 = the three
band terms; E = E12 + E3. The calibration chosen is the lowest E among points none of whose runs is flagged
"(lossy)" (below); the lowest E overall is printed too. A point where any scene lies outside the flowing window
mu_s < tan(theta) / (1 - a tan(theta)) < mu_m (e.g. a = 0.4 at 31 deg) cannot reproduce
S3 at all: its E is reported as inf (E12 is still shown).

Every run uses the marching solver with cells graded 30x towards the surface
(surface_grading = 30): 50 cells across the coupled and flow runs (the S1 lengths change by
2-3 % from 50 to 100 cells), 400 across the S2 runs (--nxi-slip), whose f = 0.8 onset sits in
the sub-surface segregation shock and converges slowly (at a = 0, c = 0.4: 161 / 96 / 72 / 61 d
for the 5 % slip run with 50 / 100 / 200 / 400 cells). The heavy-flux drift of the paper's
non-conservative species equation grows as c falls; each run records the fraction of the inlet
light (heavy) flux lost by the outlet, a run losing >= 99 % of a species (or whose outlet f
collapses to one species) is degenerate and not counted, >= 90 % is counted but flagged
"(lossy)". The chute length of each run is scaled with
c from the c = 3 distance (L ~ c) and doubled until the
distance is reached. Runs go to <out>/a<a>_c<c>/<run>/ (default
runs/calibration/), finished runs are skipped (resumable), and the measured numbers are
collected in <out>/results.json and tabulated (markdown) in <out>/calibration.md and in
docs/results/calibration.md (``--table FILE`` elsewhere), which docs/paper-figures.md includes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
# what the tables' figures depend on (the calibration's scan): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/marching", "chutefem/runs",
)

CASES = ROOT / "cases"

from chutefem.provenance import table_note

# run name -> (base case, overrides, what is measured, c = 3 distance used to size the chute)
RUNS = {
    "ycom_r1.5_t29": ("default.yaml", ["chute.theta_deg=29", "material.density_ratio=1.5",
                                       "inlet.concentration.value=0.5"], "L_seg", 15421.0),
    "ycom_r2.7_t29": ("default.yaml", ["chute.theta_deg=29", "material.density_ratio=2.7",
                                       "inlet.concentration.value=0.5"], "L_seg", 8809.0),
    "slip0.05": ("segregation_slip.yaml", ["flow.slip_fraction=0.05"], "x_f0.8", 5006.0),
    "slip0.30": ("segregation_slip.yaml", ["flow.slip_fraction=0.30"], "x_f0.8", 11747.0),
    "lseg_r2_t31": ("default.yaml", ["chute.theta_deg=31", "material.density_ratio=2.0",
                                     "inlet.concentration.value=0.5"], "L_seg", 8269.0),
    "lseg_r1.1_t29": ("default.yaml", ["chute.theta_deg=29", "material.density_ratio=1.1",
                                       "inlet.concentration.value=0.5"], "L_seg", 19024.0),
    "lseg_r2_t25": ("default.yaml", ["chute.theta_deg=25", "material.density_ratio=2.0",
                                     "inlet.concentration.value=0.5"], "L_seg", 24962.0),
}
# monodisperse L_flow: depends on a only (no f, no c)
FLOWS = {
    "flow_t25": ("flow.yaml", ["chute.theta_deg=25"], "L_flow", 2000.0),
    "flow_t29": ("flow.yaml", ["chute.theta_deg=29"], "L_flow", 2000.0),
    "flow_t31": ("flow.yaml", ["chute.theta_deg=31"], "L_flow", 3000.0),
}
TARGETS = {"ycom_r1.5_t29": 2000.0, "ycom_r2.7_t29": 1000.0, "slip0.05": 250.0, "slip0.30": 500.0}
BANDS = {  # S3: (segregation run, flow run, lower bound, upper bound) of L_seg / L_flow
    "R31": ("lseg_r2_t31", "flow_t31", 0.5, 2.0),
    "R1.1": ("lseg_r1.1_t29", "flow_t29", 5.0, math.inf),
    "R25": ("lseg_r2_t25", "flow_t25", 5.0, math.inf),
}
L_MIN, L_MAX = 2000.0, 80000.0
LOSS_MAX = 0.99  # outlet lost >= 99 % of one species' inlet flux (or f collapsed): degenerate, not counted
LOSS_FLAG = 0.9  # >= 90 % lost: counted, but flagged "(lossy)" in the table


def _tag(v: float) -> str:
    return f"{v:g}"


def chute_length(ref_c3: float, c: float, kind: str) -> float:
    factor = 2.5 if kind == "x_f0.8" else 3.5  # coupled runs: long enough for Delta y_com to saturate
    if kind == "L_flow":
        return 12000.0
    L = factor * ref_c3 * c / 3.0
    return float(min(L_MAX, max(L_MIN, 500.0 * math.ceil(L / 500.0))))


def first_x_reaching(fields, level):
    """make_figures.first_x_reaching (imported from there so the measurement is the same)."""
    sys.path.insert(0, str(HERE))
    from make_figures import first_x_reaching as fxr

    return fxr(fields, level)


def solve_one(out: str, base: str, sets: list[str], kind: str, L: float, numerics: list[str]) -> dict:
    """Run one case (resumable: an existing summary.json is reused), doubling L until measured."""
    from chutefem.errors import ChutefemError, NoSteadyFlowError
    from chutefem.loading import load_case
    from chutefem.runs.dispatch import run_case
    from chutefem.runs.folder import read_run, read_summary

    while True:
        folder = Path(out) / f"L{L:g}"
        failed = Path(out) / f"L{L:g}.failed.json"  # failures are remembered too (resumable)
        if failed.is_file():
            return json.loads(failed.read_text())
        if not (folder / "summary.json").is_file():
            try:
                case = load_case(CASES / base, sets + numerics + [f"chute.length={L:g}"])
                run_case(case, "marching", folder, force=False, log=lambda *a, **k: None)
            except NoSteadyFlowError as exc:
                return {"status": "no_flow", "reason": str(exc).split(":")[0], "L": L}
            except ChutefemError as exc:
                res = {"status": "failed", "reason": str(exc)[:300], "L": L}
                failed.parent.mkdir(parents=True, exist_ok=True)
                failed.write_text(json.dumps(res))
                return res
        sm = read_summary(folder)
        res = {"status": "ok", "L": L, "folder": str(folder), "wall_s": sm.get("wall_time_s"), "numerics": numerics,
               "dycom_outlet": sm.get("dycom_outlet"), "f_max": sm.get("f_max"),
               "species_flux_drift": sm.get("species_flux_drift"),
               "species_flux_outlet_change": sm.get("species_flux_outlet_change")}
        if kind != "L_flow":
            run = read_run(folder)
            fields = {"x": run.x, "xi": run.xi, **run.fields}
            f_out = fields["f"][-1]
            res["f_outlet_range"] = [float(f_out.min()), float(f_out.max())]
            # the paper's non-conservative species equation can drive one species out of the
            # layer altogether (heavy flux drifting to the total flux): Delta y_com is then
            # meaningless and the distance is not a segregation length
            # fraction of the inlet light (heavy) volume flux lost by the outlet: with the
            # total mass flux imposed, a heavy-flux drift d removes d r f_T / (1 - f_T) of the
            # light flux (uniform inlet f_T)
            d_out = sm.get("species_flux_outlet_change") or 0.0
            cm = sm["case"]
            r_, fT = cm["material"]["density_ratio"], cm["inlet"]["concentration"].get("value", 0.5)
            res["light_flux_lost"] = float(d_out * r_ * fT / (1.0 - fT)) if sm["case"]["scene"] == "coupled" else 0.0
            res["heavy_flux_lost"] = float(-d_out)
            res["degenerate"] = bool(f_out.min() > 0.98 or f_out.max() < 0.02
                                     or max(res["light_flux_lost"], res["heavy_flux_lost"]) >= LOSS_MAX)
        if kind == "x_f0.8":
            val = first_x_reaching(fields, 0.8)
            res["basis"] = "first x where max_y f = 0.8"
        else:
            val = sm.get(kind)
            res["basis"] = sm.get(f"{kind}_basis")
            res["reason"] = sm.get(f"{kind}_reason")
        res["value"] = val
        if val is not None or L >= L_MAX:
            return res
        L = min(L_MAX, 2.0 * L)


def misfit(meas: dict) -> dict:
    """Per-statement residuals and the total misfit for one (a, c) point."""
    out = {"terms": {}, "ratios": {}}
    e12 = 0.0
    for run, target in TARGETS.items():
        m = meas.get(run, {})
        v = m.get("value")
        if m.get("status") != "ok" or v is None or v <= 0 or m.get("degenerate"):
            out["terms"][run] = math.inf
            e12 = math.inf
            continue
        t = math.log(v / target)
        out["terms"][run] = t * t
        e12 += t * t
    e3 = 0.0
    for key, (seg, flow, lo, hi) in BANDS.items():
        ms, mf = meas.get(seg, {}), meas.get(flow, {})
        if ms.get("status") != "ok" or mf.get("status") != "ok" or not ms.get("value") or not mf.get("value"):
            out["ratios"][key] = None
            out["terms"][key] = math.inf
            e3 = math.inf
            continue
        R = ms["value"] / mf["value"]
        out["ratios"][key] = R
        if ms.get("degenerate"):
            out["terms"][key] = math.inf
            e3 = math.inf
            continue
        d = math.log(lo / R) if R < lo else (math.log(R / hi) if R > hi else 0.0)
        out["terms"][key] = d * d
        e3 += d * d
    out["E12"], out["E3"], out["E"] = e12, e3, e12 + e3
    return out


def _fmt(v, nd=0):
    if v is None:
        return "—"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.{nd}f}"


_OWN = object()


def _cell(m: dict, value=_OWN, nd=0) -> str:
    """A table cell: the value, or why there is none (no flowing state, failed, degenerate)."""
    st = m.get("status")
    if st == "no_flow":
        return "no flow"
    if st == "failed":
        return "failed"
    v = m.get("value") if value is _OWN else value
    txt = _fmt(v, nd)
    if m.get("degenerate"):
        return txt + " (deg.)"
    lost = max(m.get("light_flux_lost") or 0.0, m.get("heavy_flux_lost") or 0.0)
    return txt + " (lossy)" if lost >= LOSS_FLAG else txt


def table(results: dict) -> str:
    rows = []
    for meas in results.values():
        rows.append((meas["a"], meas["c"], meas, misfit(meas)))
    rows.sort(key=lambda r: (r[0], r[1]))
    hdr = ("| a | c | S1: L_seg r=1.5 (paper 2000 d) | S1: L_seg r=2.7 (1000 d) | S2: f=0.8 at 5 % slip (250 d) "
           "| S2: 30 % slip (500 d) | S3a: L_seg/L_flow 31°, r=2 ([0.5, 2]) | S3b: r=1.1, 29° (≥ 5) "
           "| S3c: r=2, 25° (≥ 5) | light flux lost (max) | E12 | E3 | E |")
    lines = [hdr, "|" + "---|" * 13]
    for a, c, meas, mf in rows:
        R = mf["ratios"]
        cells = [_cell(meas.get(k, {})) for k in TARGETS]
        for key, (seg, flow, _lo, _hi) in BANDS.items():
            ms = meas.get(seg, {})
            mflow = meas.get(flow, {})
            if mflow.get("status") == "no_flow":
                cells.append("no flow")
            elif mflow.get("status") == "failed":
                cells.append("failed")
            else:
                cells.append(_cell(ms, R[key], 2 if key == "R31" else 1))
        losses = [m["light_flux_lost"] for m in meas.values()
                  if isinstance(m, dict) and m.get("light_flux_lost") is not None and not m.get("degenerate")]
        cells.append(f"{100 * max(losses):.0f} %" if losses else "—")
        lines.append(f"| {a:g} | {c:g} | " + " | ".join(cells)
                     + f" | {_fmt(mf['E12'], 3)} | {_fmt(mf['E3'], 3)} | {_fmt(mf['E'], 3)} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", default="0,0.2,0.4", help="comma-separated anisotropy values")
    ap.add_argument("--c", default=",".join(f"{v:.3g}" for v in np.geomspace(0.1, 1.5, 8)),
                    help="comma-separated drag coefficients (default: 8 log-spaced in 0.1..1.5)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "calibration")
    ap.add_argument("--only", default="", help="comma-separated run names (default: all)")
    ap.add_argument("--nxi", type=int, default=50, help="cells across the layer, coupled and flow runs")
    ap.add_argument("--nxi-slip", type=int, default=400,
                    help="cells across the layer for the S2 (uniform-shear) runs: the f = 0.8 onset sits in the "
                         "sub-surface shock and converges only slowly (nxi 50/100/200/400: 161/96/72/61 d at c = 0.4)")
    ap.add_argument("--table-only", action="store_true")
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "calibration.md")
    args = ap.parse_args(argv)
    numerics = [f"numerics.nxi={args.nxi}", "numerics.surface_grading=30"]
    numerics_slip = [f"numerics.nxi={args.nxi_slip}", "numerics.surface_grading=30"]
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    res_path = out / "results.json"
    results = json.loads(res_path.read_text()) if res_path.is_file() else {}

    if not args.table_only:
        avals = [float(s) for s in args.a.split(",") if s]
        cvals = [float(s) for s in args.c.split(",") if s]
        only = set(s for s in args.only.split(",") if s)
        tasks = {}
        for a in avals:
            for name, (base, sets, kind, ref) in FLOWS.items():
                if only and name not in only:
                    continue
                tasks[(a, None, name)] = (str(out / f"a{_tag(a)}" / name), base,
                                          sets + [f"material.a={a:g}"], kind, chute_length(ref, 3.0, kind), numerics)
            for c in cvals:
                for name, (base, sets, kind, ref) in RUNS.items():
                    if only and name not in only:
                        continue
                    slip = kind == "x_f0.8"
                    folder = name + (f"_nxi{args.nxi_slip}" if slip and args.nxi_slip != 50 else "")
                    tasks[(a, c, name)] = (str(out / f"a{_tag(a)}_c{_tag(c)}" / folder), base,
                                           sets + [f"material.a={a:g}", f"material.c={c:g}"], kind,
                                           chute_length(ref, c, kind), numerics_slip if slip else numerics)
        flows: dict = {}
        with ProcessPoolExecutor(max_workers=args.jobs) as ex:
            futs = {ex.submit(solve_one, *spec): key for key, spec in tasks.items()}
            for fut in as_completed(futs):
                a, c, name = futs[fut]
                try:
                    r = fut.result()
                except Exception as exc:
                    r = {"status": "failed", "reason": repr(exc)[:300]}
                if c is None:
                    flows[(a, name)] = r
                    for meas in results.values():
                        if math.isclose(meas["a"], a):
                            meas[name] = r
                else:
                    meas = results.setdefault(f"a{_tag(a)}_c{_tag(c)}", {"a": a, "c": c})
                    meas[name] = r
                print(f"a={a:g} c={c if c is None else f'{c:g}'} {name}: {r.get('status')} "
                      f"value={r.get('value')} L={r.get('L')}", flush=True)
                res_path.write_text(json.dumps(results, indent=1))
        # flow results of every a also go to the points run before this call
        for (a, name), r in flows.items():
            for meas in results.values():
                if math.isclose(meas["a"], a):
                    meas[name] = r
        res_path.write_text(json.dumps(results, indent=1))

    # points measured in earlier calls share the a-only flow runs of the same a
    for meas in results.values():
        for name in FLOWS:
            if name not in meas:
                for other in results.values():
                    if math.isclose(other["a"], meas["a"]) and name in other:
                        meas[name] = other[name]
                        break
    md = table(results)
    finite = [(misfit(m)["E"], k) for k, m in results.items() if math.isfinite(misfit(m)["E"])]
    best = min(finite) if finite else None

    def flagged(m):
        return any(isinstance(r, dict) and max(r.get("light_flux_lost") or 0.0, r.get("heavy_flux_lost") or 0.0)
                   >= LOSS_FLAG for r in m.values())

    robust = [(e, k) for e, k in finite if not flagged(results[k])]
    rbest = min(robust) if robust else None
    text = md
    if best:
        text += f"\n\nlowest E: {best[1]} (E = {best[0]:.4f})"
    if rbest:
        text += (f"\nlowest E among points with no run losing >= {100 * LOSS_FLAG:.0f} % of a species "
                 f"(the chosen calibration): {rbest[1]} (E = {rbest[0]:.4f})")
    (out / "calibration.md").write_text(text + "\n")
    args.table.parent.mkdir(parents=True, exist_ok=True)
    command = [sys.argv[0], *(sys.argv[1:] if argv is None else argv)]
    args.table.write_text(table_note(command, ROOT) + " Marching solver, cells graded 30 towards the surface; "
                       "distances in d.\n\n" + text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
