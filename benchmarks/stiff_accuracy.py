"""Both solvers at their defaults on stiff cases a new user would try, against a fine marching reference.

Rows: density ratios 4-7, a low inclination, a near-plug table inlet, the conservative transport
(each a few ``--set`` on cases/default.yaml). Per row, ``chutefem run`` with the FEM at its defaults
and with the marching solver at its defaults, interleaved, ``--repeat`` times; wall time: the
median of summary.json's ``wall_time_s`` (the solve, as each run reports it; the FEM's includes its
marching start, which its cross-check reuses); "of it the start": the median of that start's own
wall time (summary.json ``marching_difference.marching_wall_time_s``: a march at the FEM's nxi
with loose steps). Errors: max over x = 0.1 L, 0.25 L, 0.5 L, L of |h / h_ref - 1|,
|v_avg / v_ref - 1| and |Delta y_com - ref| (d), against marching nxi 400 graded 10, rtol 1e-8
(computed once per row, kept under RUNS/<row>/reference, RUNS = ``--runs``, default
runs/stiff_accuracy).

    python benchmarks/stiff_accuracy.py [--repeat 3] [--only r5_25,plug_r3_27] [--fem-set KEY=VALUE] [--runs DIR]

Writes docs/results/stiff_accuracy.md (included by docs/stiff-cases.md; ``--table`` elsewhere).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from harness import ROOT, add_arguments, chutefem, interleaved, median, summary, write_table
from stiff_matrix import plug_table

from chutefem.runs.difference import differences
from chutefem.runs.folder import read_run

# what the table's figures depend on (the runs' errors and wall times): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py", "chutefem/solution.py",
)

BASE = ROOT / "cases" / "default.yaml"
REFERENCE = ["numerics.nxi=400", "numerics.surface_grading=10", "numerics.rtol=1e-8"]
QUANTITIES = ("h", "v_avg", "dycom")
METHODS = ("fem", "marching")


def rows(tables: Path) -> dict[str, tuple[str, list[str]]]:
    """Row id -> (label, ``--set`` overrides of cases/default.yaml)."""
    plug = plug_table(tables / "plug_u5_h25.csv", h0=25.0)
    return {
        "r5_25": ("r = 5, 25 deg, f_T 0.5", ["material.density_ratio=5"]),
        "r7_29": ("r = 7, 29 deg, f_T 0.3, h0 20, L 800",
                  ["material.density_ratio=7", "chute.theta_deg=29", "inlet.concentration.value=0.3",
                   "inlet.height=20", "chute.length=800"]),
        "r4_21.5": ("r = 4, 21.5 deg, f_T 0.5", ["material.density_ratio=4", "chute.theta_deg=21.5"]),
        "plug_r3_27": ("r = 3, 27 deg, near-plug table inlet, h0 25, L 800",
                       ["material.density_ratio=3", "chute.theta_deg=27", "chute.length=800",
                        "inlet.velocity.profile=table", f"inlet.velocity.file={plug}", "inlet.velocity.mean=null",
                        "inlet.height=25"]),
        "cons_r6": ("r = 6, conservative transport", ["material.density_ratio=6", "model.transport=conservative"]),
    }


def run(method: str, sets: list[str], out: Path) -> dict:
    """``chutefem run`` of the default case with ``sets`` into ``out``; its summary.json."""
    args = ["run", BASE, "--method", method, "--out", out, "--force"]
    for kv in sets:
        args += ["--set", kv]
    chutefem(args)
    return summary(out)


def reference(store: Path, rid: str, sets: list[str]) -> Path:
    """The row's reference run folder under ``store`` (marching REFERENCE), solved once and kept."""
    ref = store / rid / "reference"
    if not (ref / "summary.json").exists():
        print(f"{rid}: the reference (marching nxi 400 graded 10, rtol 1e-8) ...", flush=True)
        run("marching", sets + REFERENCE, ref)
    return ref


def errors(run_dir: Path, ref_dir: Path) -> dict[str, float]:
    """The run's difference from the reference at x = 0.1 L .. L (runs/difference.py, compare's table):
    max relative in h and v_avg, max absolute in Delta y_com."""
    ref = read_run(ref_dir)
    table, _ = differences(read_run(run_dir), ref, float(ref.x[-1]))
    return {q: table[q] for q in QUANTITIES}


def measure(sets: list[str], fem_sets: list[str], ref: Path, work: Path, repeat: int) -> dict:
    """Both methods, taking turns run by run: the median wall time, the errors, the FEM's Newton count."""
    last, starts = {}, []

    def one(method: str, _: int) -> float:
        last[method] = run(method, sets + (fem_sets if method == "fem" else []), work / method)
        if method == "fem":
            starts.append(last[method]["marching_difference"]["marching_wall_time_s"])
        return last[method]["wall_time_s"]

    walls = interleaved(METHODS, repeat, one)
    out = {m: {"wall": median(walls[m])} | errors(work / m, ref) for m in METHODS}
    out["fem"] |= {"newton": last["fem"]["newton_iterations"], "start": median(starts)}
    return out


def cell(err: dict, key: str) -> str:
    return f"{err[key]:.2g} d" if key == "dycom" else f"{err[key]:.1e}"


def table_rows(results: dict, labels: dict) -> list[str]:
    lines = ["| case | FEM: h, v_avg, Delta y_com | marching: h, v_avg, Delta y_com | FEM as accurate in | "
             "FEM wall s (Newton its) | of it the start s | marching wall s | wall ratio |",
             "|---|---|---|---|---|---|---|---|"]
    for rid, res in results.items():
        fem, march = res["fem"], res["marching"]
        ok = sum(fem[q] <= march[q] for q in QUANTITIES)
        lines.append(f"| {labels[rid]} | {', '.join(cell(fem, q) for q in QUANTITIES)} | "
                     f"{', '.join(cell(march, q) for q in QUANTITIES)} | {ok} of 3 | "
                     f"{fem['wall']:.2f} ({fem['newton']}) | {fem['start']:.2f} | {march['wall']:.2f} | "
                     f"{fem['wall'] / march['wall']:.2f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=None, help="comma-separated row ids (default: every row)")
    ap.add_argument("--fem-set", dest="fem_sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a setting of the FEM runs only (a variant of its defaults)")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "stiff_accuracy",
                    help="where the references (and the inlet table) are kept (default runs/stiff_accuracy)")
    add_arguments(ap, repeat=3, table=ROOT / "docs" / "results" / "stiff_accuracy.md", src=False)
    a = ap.parse_args()
    store = a.runs.resolve()
    every = rows(store / "_tables")
    ids = a.only.split(",") if a.only else list(every)
    unknown = [rid for rid in ids if rid not in every]
    if unknown:
        raise SystemExit(f"--only: no row {', '.join(unknown)}; the rows are {', '.join(every)}")
    results = {}
    with tempfile.TemporaryDirectory(prefix="chutefem_stiffacc_") as work:  # the timed runs' folders
        for rid in ids:
            sets = every[rid][1]
            ref = reference(store, rid, sets)
            results[rid] = measure(sets, a.fem_sets, ref, Path(work) / rid, a.repeat)
            print(rid, results[rid], flush=True)
    lines = table_rows(results, {rid: every[rid][0] for rid in ids})
    print("\n".join(lines))
    variant = f" FEM with {', '.join(a.fem_sets)}." if a.fem_sets else ""
    write_table(a.table, lines, sys.argv, ROOT, (
        f"Both solvers at their defaults (FEM 125 x 50 graded 10 in xi and x, marching nxi 50 graded 10); wall: "
        f"median of {a.repeat} interleaved runs of summary.json wall_time_s; errors max over x = 0.1 L, 0.25 L, "
        "0.5 L, L against marching nxi 400 graded 10, rtol 1e-8 (relative in h and v_avg, absolute in d for "
        "Delta y_com). Of it the start: the FEM's marching start (nxi of the FEM, loose steps), which its "
        "cross-check reuses." + variant))
    print(f"wrote {a.table.relative_to(ROOT) if a.table.is_relative_to(ROOT) else a.table}")


if __name__ == "__main__":
    main()
