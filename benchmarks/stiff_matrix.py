"""Stiff / extreme case matrix: one axis at a time away from the base case.

Runs every row through the CLI (one case at a time, each run capped by a
timeout), records converged / the named cause of failure, and writes
docs/results/stiff_matrix.{md,csv} (``--resolution paper``, the default:
meshes as accurate as the paper's 1000 x 100, see docs/accuracy-and-cost.md)
or docs/results/stiff_matrix_coarse.{md,csv} (``--resolution coarse``: the
CI-sized meshes of tests/test_stiff.py), and beside each table its summary
(``*_summary.md``: per method and transport the outcomes and the contract's
figures) and the FEM runs' built-in cross-checks per resolution class
(``*_crosscheck.md``); docs/stiff-cases.md includes them. Resumable: a row whose
``summary.json`` exists (or whose failure record ``failure.json`` exists) is
not run again; pass ``--rerun-failed`` to retry failures, ``--only SUBSTR`` to
restrict the rows.

    python benchmarks/stiff_matrix.py [--resolution paper|coarse] [--timeout 300]
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
import time
from pathlib import Path

from harness import ROOT as REPO
from harness import chutefem

from chutefem.provenance import table_note

RESULTS = REPO / "docs" / "results"

# what the tables' figures depend on (every row's outcome, Newton counts, fluxes and FEM-marching differences):
# tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py", "chutefem/errors.py",
)

BASE = REPO / "cases" / "default.yaml"
FLOW = REPO / "cases" / "flow.yaml"

# FEM mesh of most rows, of the L = 20000 and L = 10 rows, and the marching cells, per resolution.
# "paper": at least as accurate as the paper's 1000 x 100 on the default case (docs/accuracy-and-cost.md).
# the coarse rows were measured on uniform cells (the coupled scene defaults to graded ones)
UNIFORM = ["numerics.surface_grading=1", "numerics.inlet_grading=1"]
RESOLUTIONS = {
    "paper": {"fem": ["numerics.nx=250", "numerics.nxi=50", "numerics.surface_grading=10", "numerics.inlet_grading=10"],
              "L20000": ["numerics.nx=500", "numerics.nxi=50", "numerics.surface_grading=10",
                         "numerics.inlet_grading=100"],
              "L10": ["numerics.nx=20", "numerics.nxi=50", "numerics.surface_grading=10", "numerics.inlet_grading=1"],
              "marching": ["numerics.nxi=100", "numerics.surface_grading=10"],
              "text": "FEM 250 x 50, surface_grading 10, inlet_grading 10 (L = 20000: 500 x 50, inlet_grading 100; "
                      "L = 10: 20 x 50), marching nxi = 100, surface_grading = 10"},
    "coarse": {"fem": ["numerics.nx=100", "numerics.nxi=20", *UNIFORM],
               "L20000": ["numerics.nx=150", "numerics.nxi=20", *UNIFORM],
               "L10": ["numerics.nx=10", "numerics.nxi=20", *UNIFORM],
               "marching": ["numerics.nxi=40", "numerics.surface_grading=10"],
               "text": "FEM 100 x 20 uniform (L = 20000: 150 x 20, L = 10: 10 x 20), marching nxi = 40, "
                       "surface_grading = 10"},
}


def plug_table(path: Path, h0: float = 25.0, u_top: float = 5.0, layer: float = 1.0) -> Path:
    """Nearly plug inlet: u = u_top except a thin linearly sheared base layer."""
    path.parent.mkdir(parents=True, exist_ok=True)
    ys = [0.0, 0.25 * layer, 0.5 * layer, 0.75 * layer, layer, 2 * layer, h0]
    us = [0.0, 0.25 * u_top, 0.5 * u_top, 0.75 * u_top, u_top, u_top, u_top]
    path.write_text("y,u\n" + "".join(f"{y:g},{u:g}\n" for y, u in zip(ys, us)))
    return path


def rows(root: Path, res: dict):
    """(id, axis, value, case file, extra --set, methods, fem mesh override)."""
    both = ("fem", "marching")
    out = []
    out.append(("base", "base", "default", BASE, [], both, None))
    for r in (1.01, 2.7, 5.0, 10.0):
        out.append((f"r{r:g}", "density ratio r", f"{r:g}", BASE, [f"material.density_ratio={r}"], both, None))
    for f in (0.01, 0.5, 0.99):
        out.append((f"fT{f:g}", "f_T", f"{f:g}", BASE, [f"inlet.concentration.value={f}"], both, None))
    for th in (20.36, 28.9, 37.45):
        out.append((f"theta{th:g}", "theta (coupled)", f"{th:g}", BASE, [f"chute.theta_deg={th}"], both, None))
    for th in (20.36, 28.9, 37.45):
        out.append((f"flow_theta{th:g}", "theta (flow)", f"{th:g}", FLOW, [f"chute.theta_deg={th}"], both, None))
    plug = plug_table(root / "_tables" / "plug_u5_h25.csv")
    plug_sets = ["inlet.velocity.profile=table", f"inlet.velocity.file={plug}", "inlet.velocity.mean=null"]
    out.append(("plug", "inlet", "near-plug table (u=5, 1 d sheared base)", BASE,
                [*plug_sets], both, None))
    for h0 in (5.0, 25.0, 100.0):
        out.append((f"bagnold_h{h0:g}", "inlet", f"bagnold h0={h0:g}", BASE,
                    ["inlet.velocity.profile=bagnold", f"inlet.height={h0}"], both, None))
    out.append(("L20000", "length", "20000", BASE, ["chute.length=20000"], both, res["L20000"]))
    out.append(("L10", "length", "10", BASE, ["chute.length=10"], both, res["L10"]))
    for ub in (0.0, 1.0, 2.5, 4.9, 5.0):
        out.append((f"slip{ub:g}", "slip u_b", f"{ub:g}", BASE, [f"base.slip_velocity={ub}"], both, None))
    out += combinations(plug_sets, res)
    for s in (True, False):
        out.append((f"supg_{str(s).lower()}", "numerics.supg", str(s).lower(), BASE,
                    [f"numerics.supg={str(s).lower()}"], ("fem",), None))
    # diagnostic probes: is a failure above a budget / resolution limit or a real stall?
    fem = ("fem",)
    it300 = ["numerics.newton_max_it=300"]
    out += [
        ("probe_flow_theta20.36_it300", "probe", "flow theta 20.36, newton_max_it 300", FLOW,
         ["chute.theta_deg=20.36", *it300], fem, None),
        ("probe_theta20.36_it300", "probe", "coupled theta 20.36, newton_max_it 300", BASE,
         ["chute.theta_deg=20.36", *it300], fem, None),
        ("probe_plug_it300", "probe", "near-plug, newton_max_it 300", BASE,
         [*plug_sets, *it300], fem, None),
        ("probe_bagnold_h5_it300", "probe", "bagnold h0=5, newton_max_it 300", BASE,
         ["inlet.velocity.profile=bagnold", "inlet.height=5.0", *it300], fem, None),
        ("probe_r10_it100", "probe", "r 10, newton_max_it 100", BASE,
         ["material.density_ratio=10", "numerics.newton_max_it=100"], fem, None),
        ("probe_r10_grading10", "probe", "r 10, FEM surface_grading 10", BASE,
         ["material.density_ratio=10", "numerics.surface_grading=10"], fem, None),
        *[(f"probe_flow_theta{th:g}", "probe", f"flow theta {th:g} (default budget)", FLOW,
           [f"chute.theta_deg={th}"], fem, None) for th in (20.66, 21.16)],
        ("probe_base_grading10", "probe", "base, FEM surface_grading 10", BASE,
         ["numerics.surface_grading=10"], fem, None),
        ("probe_r5_grading10", "probe", "r 5, FEM surface_grading 10", BASE,
         ["material.density_ratio=5", "numerics.surface_grading=10"], fem, None),
    ]
    return out


def combinations(plug_sets: list[str], res: dict) -> list:
    """The combinations that bite, each with the paper's and the conservative transport:
    r in {1.01, 2.7, 5, 10, 20} at 25 and 29 deg; r = 5 at both ends of the flowing window, with f_T near
    0 and 1, behind the near-plug inlet, on a 40000 d chute and with slip 4.9."""
    both = ("fem", "marching")
    combos = [(f"r{r:g}_theta{th:g}", "r x theta", f"r {r:g}, theta {th:g}",
               [f"material.density_ratio={r}", f"chute.theta_deg={th}"], None)
              for th in (25.0, 29.0) for r in (1.01, 2.7, 5.0, 10.0, 20.0)]
    r5 = ["material.density_ratio=5"]
    combos += [(f"r5_theta{th:g}", "r = 5 x theta", f"theta {th:g}", [*r5, f"chute.theta_deg={th}"], None)
               for th in (20.36, 37.45)]
    combos += [(f"r5_fT{f:g}", "r = 5 x f_T", f"f_T {f:g}", [*r5, f"inlet.concentration.value={f}"], None)
               for f in (0.01, 0.99)]
    combos += [("r5_plug", "r = 5 x inlet", "near-plug table", [*r5, *plug_sets], None),
               ("r5_L40000", "r = 5 x length", "40000", [*r5, "chute.length=40000"], res["L20000"]),
               ("r5_slip4.9", "r = 5 x slip u_b", "4.9", [*r5, "base.slip_velocity=4.9"], None)]
    out = []
    one_axis = {f"r{r:g}_theta25" for r in (1.01, 2.7, 5.0, 10.0)}  # the paper transport's are the r rows above
    for rid, axis, value, sets, mesh in combos:
        for transport in ("conservative",) if rid in one_axis else ("paper", "conservative"):
            suffix = "" if transport == "paper" else "_cons"
            out.append((rid + suffix, axis, f"{value}, {transport}", BASE, [*sets, f"model.transport={transport}"],
                        both, mesh))
    return out


SNES_REASONS = {-1: "function domain", -2: "function count", -3: "linear solve failed", -4: "NaN/Inf residual",
                -5: "max iterations", -6: "line search failed", -8: "local minimum", -9: "divergence tolerance"}


def first_line(text: str) -> str:
    """The named cause: the message's first sentence, Newton failures condensed to stage / r / reason / worst."""
    text = " ".join(text.split()).replace(f"{REPO}/", "")  # a committed table carries no machine path
    if text.startswith("error: "):
        text = text[len("error: "):]
    m = re.match(r"Newton did not converge for case '[^']*' at stage '([^']*)' on mesh (\S+) \(r = ([^;]+); "
                 r"(?:SNES reason (-?\d+)|([^;]+)); last residuals: ([^;]+); "
                 r"largest residual: (.*?) \(\|R\| = ([^)]+)\)\)", text)
    if m:
        stage, mesh, r, code, why, hist, where, worst = m.groups()
        why = f"SNES {code} ({SNES_REASONS.get(int(code), '?')})" if code else why
        last = hist.split(",")[-1].strip()
        return (f"Newton failed at stage '{stage}' (mesh {mesh}, r = {r}): {why}, |F| = {last}; "
                f"largest residual: {where} ({worst})")
    m = re.search(r"MUMPS error in (\w+): INFOG\(1\)=(-?\d+)", text)
    if text.startswith("internal error") and m:
        return (f"internal error: uncaught PETSc error in SNESSolve, MUMPS {m.group(1)} INFOG(1)={m.group(2)}")
    for stop in (". ",):
        i = text.find(stop)
        if 0 < i < 300:
            return text[: i + 1].strip()
    return text[:300]


def run_one(row, method, root, timeout, python, rerun_failed, res):
    rid, axis, value, case, sets, _methods, mesh = row
    out = root / rid / method
    summary = out / "summary.json"
    failure = root / rid / f"{method}.failure.json"
    if summary.is_file():
        return json.loads(summary.read_text()) | {"_status": "converged", "_exit": 0}
    if failure.is_file() and not rerun_failed:
        rec = json.loads(failure.read_text())
        if rec.get("_stderr"):
            rec["_status"] = first_line(rec["_stderr"])
        return rec
    mesh_sets = mesh if (mesh and method == "fem") else res[method]
    # the case relative to the repository (the cwd): its path appears in messages that reach the table
    args = ["run", str(case.relative_to(REPO)), "--method", method, "--out", str(out), "--force"]
    for s in [*sets, *mesh_sets]:
        args += ["--set", s]
    p = chutefem(args, REPO, cwd=REPO, check=False, timeout=timeout, python=python)
    wall = p.wall
    if p.returncode is None:
        rec = {"_status": f"timeout (> {timeout:g} s)", "_exit": None, "_wall": timeout, "_stderr": ""}
        failure.parent.mkdir(parents=True, exist_ok=True)
        failure.write_text(json.dumps(rec, indent=1))
        return rec
    if p.returncode == 0 and summary.is_file():
        return json.loads(summary.read_text()) | {"_status": "converged", "_exit": 0}
    stderr = p.stderr.strip()
    rec = {
        "_status": first_line(stderr) if stderr else f"exit {p.returncode} without a message",
        "_exit": p.returncode,
        "_wall": wall,
        "_stderr": stderr,
        "_traceback": "Traceback" in p.stderr,
        "_looks_finished": summary.is_file(),
        "_failed_dir": (root / rid / f"{method}.FAILED").is_dir(),
    }
    # iteration counts from the log, when the solver printed them
    lines = [ln.strip() for ln in p.stdout.splitlines()]
    stages = sum(1 for ln in lines if ln.split(" ")[0] in ("continuation", "direct", "sequencing"))
    rec["_newton_log"] = sum(1 for ln in lines if ln.startswith("newton")) - stages
    failure.parent.mkdir(parents=True, exist_ok=True)
    failure.write_text(json.dumps(rec, indent=1))
    return rec


def fmt(v, spec=".3g"):
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


COLS = ["case", "axis", "value", "method", "result", "exit", "newton", "cont.", "wall [s]",
        "f_min", "f_max", "flux_error", "species_drift", "h_outlet", "dycom_outlet",
        "dh_rel (fem-march)", "ddycom_abs (fem-march)"]


def next_utc(hhmm: str) -> float:
    """The next time of day hh:mm UTC from now, as a POSIX time (after midnight if it is already past)."""
    hours, minutes = (int(v) for v in hhmm.split(":"))
    now = time.time()
    day = now - now % 86400
    at = day + 3600 * hours + 60 * minutes
    return at if at > now else at + 86400


PROBE_REFERENCE = {"probe_base_grading10": "base", "probe_r5_grading10": "r5", "probe_plug_it300": "plug",
                   "probe_flow_theta20.36_it300": "flow_theta20.36", "probe_theta20.36_it300": "theta20.36",
                   "probe_bagnold_h5_it300": "bagnold_h5", "probe_r10_it100": "r10", "probe_r10_grading10": "r10"}


def run_row(row, root, args, res_spec, deadline) -> dict:
    """The row's runs by method (run, reused, or skipped when --no-run / --only / --stop-at say so)."""
    rid, _axis, _value, _case, _sets, methods, _mesh = row
    res = {}
    for m in methods:
        stop = deadline is not None and time.time() >= deadline
        have = (root / rid / m / "summary.json").is_file() or (root / rid / f"{m}.failure.json").is_file()
        if args.no_run or (args.only and args.only not in rid) or (stop and not have):
            if have:
                res[m] = run_one(row, m, root, args.timeout, args.python, False, res_spec)
            continue
        res[m] = run_one(row, m, root, args.timeout, args.python, args.rerun_failed, res_spec)
        print(f"{rid:18s} {m:9s} {res[m]['_status'][:90]}", flush=True)
    return res


def outlet_differences(rid, res, root) -> tuple[float | None, float | None]:
    """|h_FEM / h_march - 1| and |Delta y_com FEM - march| at the outlet, when both converged (a probe
    row has no marching run of its own: its reference row's)."""
    ref = PROBE_REFERENCE.get(rid)
    if ref and "marching" not in res and (root / ref / "marching" / "summary.json").is_file():
        res_m = json.loads((root / ref / "marching" / "summary.json").read_text()) | {"_status": "converged"}
    else:
        res_m = res.get("marching")
    if res.get("fem", {}).get("_status") != "converged" or (res_m or {}).get("_status") != "converged":
        return None, None
    fem = res["fem"]
    dh = ddy = None
    if fem.get("h_outlet") is not None and res_m.get("h_outlet") is not None:
        dh = abs(fem["h_outlet"] - res_m["h_outlet"]) / abs(res_m["h_outlet"])
    if fem.get("dycom_outlet") is not None and res_m.get("dycom_outlet") is not None:
        ddy = abs(fem["dycom_outlet"] - res_m["dycom_outlet"])
    return dh, ddy


def table_record(row, m, s, dh, ddy) -> dict:
    rid, axis, value = row[:3]
    ok = s["_status"] == "converged"
    return {
        "case": rid, "axis": axis, "value": value, "method": m,
        "result": "converged" if ok else s["_status"],
        "exit": s.get("_exit"),
        "newton": s.get("newton_iterations") if ok else (s.get("_newton_log") or None),
        "cont.": s.get("continuation_steps") if ok else None,
        "wall [s]": s.get("wall_time_s") if ok else s.get("_wall"),
        "f_min": s.get("f_min"), "f_max": s.get("f_max"),
        "flux_error": s.get("flux_error"), "species_drift": s.get("species_flux_drift"),
        "h_outlet": s.get("h_outlet"), "dycom_outlet": s.get("dycom_outlet"),
        "dh_rel (fem-march)": dh, "ddycom_abs (fem-march)": ddy,
        "_transport": s.get("transport") or ("conservative" if rid.endswith("_cons") else "paper"),
        "_crosscheck": s.get("marching_difference") if ok and m == "fem" else None,
    }


def markdown_rows(table: list[dict]) -> list[str]:
    lines = ["| " + " | ".join(COLS) + " |", "|" + "---|" * len(COLS)]
    for t in table:
        cells = []
        for c in COLS:
            v = t[c]
            if c in ("flux_error", "dh_rel (fem-march)", "ddycom_abs (fem-march)"):
                cells.append(fmt(v, ".1e"))
            elif c == "wall [s]":
                cells.append(fmt(v, ".1f"))
            elif c == "result":
                cells.append(str(v).replace("|", "\\|"))
            else:
                cells.append(fmt(v))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def span(values, spec=".2g") -> str:
    v = [x for x in values if x is not None]
    return "-" if not v else (format(min(v), spec) if min(v) == max(v) else f"{min(v):{spec}} .. {max(v):{spec}}")


def summary_rows(table: list[dict]) -> list[str]:
    """Per method and transport, over the matrix's rows (probes aside): outcomes and the contract's figures."""
    head = ("| method | transport | rows | converged | failed (exit 1 / 2) | Newton its | wall [s] | "
            "f below 0 / above 1, largest | mass flux error, largest | heavy-flux drift (conservative), largest | "
            "FEM - marching at the outlet: h (relative) | Delta y_com [d] |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for m in ("fem", "marching"):
        for transport in ("paper", "conservative"):
            rows = [t for t in table if t["method"] == m and t["_transport"] == transport
                    and not t["case"].startswith("probe")]
            ok = [t for t in rows if t["result"] == "converged"]
            if not rows:
                continue
            fails = [t for t in rows if t["result"] != "converged"]
            below = max([0.0] + [-t["f_min"] for t in ok if t["f_min"] is not None])
            above = max([0.0] + [t["f_max"] - 1.0 for t in ok if t["f_max"] is not None])
            drift = "-" if transport == "paper" else fmt(max(abs(t["species_drift"]) for t in ok), ".1e")
            lines.append(
                f"| {m} | {transport} | {len(rows)} | {len(ok)} | {sum(t['exit'] == 1 for t in fails)} / "
                f"{sum(t['exit'] == 2 for t in fails)} | {span([t['newton'] for t in ok], 'd')} | "
                f"{span([t['wall [s]'] for t in ok], '.1f')} | {below:.1e} / {above:.1e} | "
                f"{max(t['flux_error'] for t in ok):.1e} | {drift} | {span([t['dh_rel (fem-march)'] for t in ok])} | "
                f"{span([t['ddycom_abs (fem-march)'] for t in ok])} |")
    return lines


def crosscheck_rows(table: list[dict]) -> list[str]:
    """The FEM runs' built-in cross-checks (runs/crosscheck.py) per resolution class: the largest
    differences from the marching solution on the same cells, and the runs over the class's bounds."""
    head = ("| class | bounds: h, v_avg / Delta y_com | FEM runs | largest h (run) | largest v_avg (run) | "
            "largest Delta y_com [d] (run) | over the bounds |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    checked = [t for t in table if t["_crosscheck"] and "differences" in t["_crosscheck"]]
    for cls in sorted({t["_crosscheck"]["resolution_class"] for t in checked}, key=str):
        runs = [t for t in checked if t["_crosscheck"]["resolution_class"] == cls]
        bounds = runs[0]["_crosscheck"].get("bounds")
        cells = []
        for key, spec in (("h", ".1e"), ("v_avg", ".1e"), ("dycom", ".2f")):
            top = max(runs, key=lambda t: t["_crosscheck"]["differences"][key])
            cells.append(f"{top['_crosscheck']['differences'][key]:{spec}} ({top['case']})")
        over = [f"{t['case']}" for t in runs if t["_crosscheck"].get("within_bounds") is False]
        bound = "-" if bounds is None else f"{bounds['h']:g} / {bounds['dycom']:g} d"
        lines.append(f"| {cls or 'none (coarser than CI)'} | {bound} | {len(runs)} | " + " | ".join(cells)
                     + f" | {', '.join(over) or 'none'} |")
    return lines


def write_tables(table: list[dict], suffix: str, note: str) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / f"stiff_matrix{suffix}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLS, extrasaction="ignore")
        w.writeheader()
        w.writerows(table)
    parts = {"": markdown_rows(table), "_summary": summary_rows(table), "_crosscheck": crosscheck_rows(table)}
    for part, lines in parts.items():
        (RESULTS / f"stiff_matrix{suffix}{part}.md").write_text(note + "\n\n" + "\n".join(lines) + "\n")
        print(f"wrote {RESULTS / f'stiff_matrix{suffix}{part}.md'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", choices=sorted(RESOLUTIONS), default="paper")
    ap.add_argument("--root", type=Path, default=None, help="default runs/stiff_matrix_<resolution>")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--only", default=None, help="run only rows whose id contains this")
    ap.add_argument("--rerun-failed", action="store_true")
    ap.add_argument("--no-run", action="store_true", help="only tabulate what exists")
    ap.add_argument("--stop-at", default=None, help="UTC HH:MM: run no new case after this")
    args = ap.parse_args(argv)
    res_spec = RESOLUTIONS[args.resolution]
    # absolute: the plug inlet's table path is written into the case, read relative to cases/
    root = (args.root or REPO / "runs" / f"stiff_matrix_{args.resolution}").resolve()
    suffix = "" if args.resolution == "paper" else f"_{args.resolution}"
    root.mkdir(parents=True, exist_ok=True)
    note = (table_note([sys.argv[0], *(sys.argv[1:] if argv is None else argv)], REPO) + " "
            "One axis at a time from cases/default.yaml (coupled r = 2, theta = 25, L = 1000, h0 = 25, "
            "linear inlet mean 5, f0 = 0.5; `theta (flow)` rows from cases/flow.yaml), then the combinations "
            "that bite, each with the paper's and the conservative transport (`_cons` rows). "
            f"Resolution '{args.resolution}': {res_spec['text']}. Timeout {args.timeout:g} s per run.")
    deadline = next_utc(args.stop_at) if args.stop_at else None
    table = []
    for row in rows(root, res_spec):
        res = run_row(row, root, args, res_spec, deadline)
        dh, ddy = outlet_differences(row[0], res, root)
        table += [table_record(row, m, res[m], dh, ddy) for m in row[5] if m in res]
    write_tables(table, suffix, note)


if __name__ == "__main__":
    main()
