"""Cost at equal accuracy on the stiff matrix: per case the marching solver at its defaults, a
ladder of FEM meshes, and the cheapest FEM mesh at least as accurate in h, v_avg and Delta y_com,
with its time over the marching solver's.

Rows: r = 5, 7, 10, 20 at 25 and 29 deg, the near-plug inlet (r = 2 and 5), both ends of the
flowing window (r = 5 at 20.36 and 37.45 deg), the conservative transport (r = 5, 10, 20), and
the rows of benchmarks/stiff_accuracy.py (each a few ``--set`` on cases/default.yaml). Errors as
stiff_accuracy.py measures them (max over x = 0.1 L .. L against marching nxi 400 graded 10,
rtol 1e-8; the references are shared with it, kept under RUNS/<row>/reference, RUNS = ``--runs``,
default runs/stiff_accuracy); times: medians of ``--repeat`` runs of summary.json's wall_time_s
and cpu_time_s, a row's configurations taking turns run by run. The cheapest is chosen by
processor time, which another session's load distorts less than wall time; both are shown. A
configuration that fails is reported as failed (the row's other figures still stand).

    python benchmarks/stiff_equal_accuracy.py [--repeat 2] [--only r5_25,plug_r5_25] [--configs fem-63x100] [--runs DIR]

Writes docs/results/stiff_equal_accuracy.md (the ratios) and stiff_equal_accuracy_all.md (every
configuration), included by docs/stiff-cases.md.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from harness import ROOT, add_arguments, interleaved, median, write_table
from stiff_accuracy import QUANTITIES, errors, reference, run
from stiff_accuracy import rows as issue_rows
from stiff_matrix import plug_table

# what the tables' figures depend on (as stiff_accuracy.py's): tests/test_results_current.py
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py", "chutefem/solution.py",
)

# name -> (label, --set overrides of the FEM runs); the marching solver runs at its defaults
FEM_CONFIGS = {
    "fem-125x50": ("FEM 125 x 50 (default)", []),
    "fem-63x75": ("FEM 63 x 75", ["numerics.nx=63", "numerics.nxi=75"]),
    "fem-63x100": ("FEM 63 x 100", ["numerics.nx=63", "numerics.nxi=100"]),
    "fem-125x75": ("FEM 125 x 75", ["numerics.nxi=75"]),
    "fem-125x100": ("FEM 125 x 100", ["numerics.nxi=100"]),
}


def matrix_rows(tables: Path) -> dict[str, tuple[str, list[str]]]:
    """Row id -> (label, ``--set`` overrides of cases/default.yaml): the stiff matrix, then
    stiff_accuracy.py's rows."""
    issue = issue_rows(tables)
    out = {"r5_25": issue["r5_25"]}
    for th in (25, 29):
        for r in (5, 7, 10, 20):
            if (r, th) != (5, 25):
                out[f"r{r}_{th}deg"] = (f"r = {r}, {th} deg", [f"material.density_ratio={r}", f"chute.theta_deg={th}"])
    plug = plug_table(tables / "plug_u5_h25.csv", h0=25.0)
    plug_sets = ["inlet.velocity.profile=table", f"inlet.velocity.file={plug}", "inlet.velocity.mean=null",
                 "inlet.height=25"]
    for r in (2, 5):
        out[f"plug_r{r}_25"] = (f"r = {r}, 25 deg, near-plug inlet, h0 25", [f"material.density_ratio={r}", *plug_sets])
    for th in (20.36, 37.45):
        out[f"r5_{th:g}"] = (f"r = 5, {th:g} deg", ["material.density_ratio=5", f"chute.theta_deg={th}"])
    for r in (5, 10, 20):
        out[f"cons_r{r}_25"] = (f"r = {r}, 25 deg, conservative transport",
                                [f"material.density_ratio={r}", "model.transport=conservative"])
    for rid, row in issue.items():
        out.setdefault(rid, row)
    return out


def measure_row(sets: list[str], configs: list[str], ref: Path, work: Path, repeat: int) -> dict:
    """config -> the row's figures: errors, median wall and processor time, Newton iterations (FEM),
    or {"failed": the end of its error}; "marching" and the FEM_CONFIGS names take turns."""
    walls: dict[str, list] = {c: [] for c in configs}
    cpus: dict[str, list] = {c: [] for c in configs}
    recs: dict[str, dict] = {c: {} for c in configs}

    def one(c: str, _: int) -> None:
        if "failed" in recs[c]:
            return
        method, extra = ("marching", []) if c == "marching" else ("fem", FEM_CONFIGS[c][1])
        try:
            s = run(method, sets + extra, work / c)
        except SystemExit as exc:  # the harness's report of a failed run
            recs[c] = {"failed": failure_cause(str(exc))}
            return
        walls[c].append(s["wall_time_s"])
        cpus[c].append(s["cpu_time_s"])
        recs[c] = {"newton": s.get("newton_iterations")}

    interleaved(configs, repeat, one)
    for c in configs:
        if "failed" not in recs[c]:
            recs[c] |= errors(work / c, ref) | {"wall": median(walls[c]), "cpu": median(cpus[c])}
    return recs


def failure_cause(report: str) -> str:
    """The cause a failed run's error paragraph names first (e.g. "Newton did not converge for case
    ... on mesh 125x50"), without the run's folder: the table is published, the folder is temporary."""
    text = " ".join(report.split("error:", 1)[-1].split())
    return text.split(" (", 1)[0].split(". ", 1)[0][:160]


def cheapest(march: dict, fems: dict) -> str | None:
    """The FEM configuration of least processor time at least as accurate as ``march`` in all three."""
    ok = [(r["cpu"], n) for n, r in fems.items() if "failed" not in r and all(r[q] <= march[q] for q in QUANTITIES)]
    return min(ok)[1] if ok else None


def times(rec: dict) -> str:
    return "" if "failed" in rec else f"{rec['cpu']:.2f} ({rec['wall']:.2f})"


def errs(rec: dict) -> str:
    return "failed" if "failed" in rec else f"{rec['h']:.1e}, {rec['v_avg']:.1e}, {rec['dycom']:.2g} d"


def tables(results: dict, labels: dict) -> tuple[list[str], list[str]]:
    """(the ratio table, the table of every configuration)."""
    ratio = ["| case | marching (nxi 50): h, v_avg, Delta y_com | cpu (wall) s | cheapest FEM at least as accurate | "
             "its h, v_avg, Delta y_com | cpu (wall) s | ratio cpu (wall) |", "|---|---|---|---|---|---|---|"]
    every = ["| case | configuration | h | v_avg | Delta y_com | Newton its | cpu (wall) s |",
             "|---|---|---|---|---|---|---|"]
    for rid, res in results.items():
        march = res["marching"]
        fems = {k: v for k, v in res.items() if k != "marching"}
        best = None if "failed" in march else cheapest(march, fems)
        if best is None:
            ratio.append(f"| {labels[rid]} | {errs(march)} | {times(march)} | none of the ladder | | | |")
        else:
            rec = fems[best]
            ratio.append(f"| {labels[rid]} | {errs(march)} | {times(march)} | {FEM_CONFIGS[best][0]} | {errs(rec)} | "
                         f"{times(rec)} | **{rec['cpu'] / march['cpu']:.2f}** ({rec['wall'] / march['wall']:.2f}) |")
        for name, rec in res.items():
            label = "marching, nxi 50" if name == "marching" else FEM_CONFIGS[name][0]
            if "failed" in rec:
                every.append(f"| {labels[rid]} | {label} | failed: {rec['failed']} | | | | |")
            else:
                every.append(f"| {labels[rid]} | {label} | {rec['h']:.2e} | {rec['v_avg']:.2e} | {rec['dycom']:.3f} | "
                             f"{rec.get('newton') or ''} | {times(rec)} |")
    return ratio, every


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=None, help="comma-separated row ids (default: every row)")
    ap.add_argument("--configs", default=",".join(FEM_CONFIGS), help="comma-separated FEM configurations")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "stiff_accuracy",
                    help="where the references (and the inlet table) are kept (default runs/stiff_accuracy)")
    add_arguments(ap, repeat=2, table=ROOT / "docs" / "results" / "stiff_equal_accuracy.md", src=False)
    a = ap.parse_args()
    store = a.runs.resolve()
    every = matrix_rows(store / "_tables")
    ids = a.only.split(",") if a.only else list(every)
    configs = a.configs.split(",")
    unknown = [rid for rid in ids if rid not in every] + [c for c in configs if c not in FEM_CONFIGS]
    if unknown:
        raise SystemExit(f"no row or configuration {', '.join(unknown)}; the rows are {', '.join(every)}; "
                         f"the configurations {', '.join(FEM_CONFIGS)}")
    results = {}
    with tempfile.TemporaryDirectory(prefix="chutefem_stiffeq_") as work:  # the timed runs' folders
        for rid in ids:
            sets = every[rid][1]
            ref = reference(store, rid, sets)
            results[rid] = measure_row(sets, ["marching", *configs], ref, Path(work) / rid, a.repeat)
            print(rid, results[rid], flush=True)
    ratio, table_all = tables(results, {rid: every[rid][0] for rid in ids})
    print("\n".join(ratio))
    note = (f"Processor and wall time: medians of {a.repeat} interleaved runs of summary.json cpu_time_s and "
            "wall_time_s (the FEM's include its marching start and cross-check); the cheapest by processor time; "
            "errors max over x = 0.1 L, 0.25 L, 0.5 L, L against marching nxi 400 graded 10, rtol 1e-8 (relative "
            "for h and v_avg, absolute in d for Delta y_com). FEM meshes graded 10 to the surface and to the "
            "inlet; marching nxi 50 graded 10, rtol 1e-6 (its defaults).")
    write_table(a.table, ratio, sys.argv, ROOT, note)
    write_table(a.table.with_name(a.table.stem + "_all.md"), table_all, sys.argv, ROOT, note)
    print(f"wrote {a.table}")


if __name__ == "__main__":
    main()
