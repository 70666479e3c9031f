"""Cost at equal accuracy on the default coupled case (r = 2, theta = 25 deg, h0 = 25, linear
inlet mean 5, f0 = 0.5, L = 1000): FEM meshes (the paper resolution 1000 x 100 and graded
meshes that are at least as accurate), the marching solver and `--method baseline`.

Each configuration is a cold start of `chutefem run` (forms cached by the JIT cache after the
first run), timed from outside, --repeat times (median); peak memory is the process's maximum RSS (/usr/bin/time).
Errors are against a reference computed once (marching, nxi 800 graded 30, rtol 1e-8; reused
from --ref when it exists): max over x in {100, 250, 500, 1000} of |h/h_ref - 1|,
|v_avg/v_ref - 1| and |Delta y_com - ref|.

    python benchmarks/equal_accuracy.py [--repeat 3] [--only fem-1000x100,marching-50]
    python benchmarks/equal_accuracy.py --set chute.theta_deg=29 --only marching-25-g10,baseline

``--set KEY=VALUE`` (repeatable) changes the case for every run, the reference included
(which is then kept under runs/bench_reference_<key>-<value>...).

Prints the table and writes it as Markdown to docs/results/equal_accuracy[_<key>-<value>...].md
(included by docs/benchmarks.md; ``--table FILE`` writes elsewhere).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from harness import ROOT, add_arguments, chutefem, median, summary, write_table

from chutefem.runs.difference import differences
from chutefem.runs.folder import read_run

# what the tables' figures depend on (the runs' errors, wall times and memory): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py",
)

CONFIGS = {
    "fem-1000x100": ("fem", {"nx": 1000, "nxi": 100, "surface_grading": 1, "inlet_grading": 1}),
    "fem-250x100-g10-ig10": ("fem", {"nx": 250, "nxi": 100, "surface_grading": 10, "inlet_grading": 10}),
    "fem-250x50-g10-ig10": ("fem", {"nx": 250, "nxi": 50, "surface_grading": 10, "inlet_grading": 10}),
    "fem-125x25-g10-ig10": ("fem", {"nx": 125, "nxi": 25, "surface_grading": 10, "inlet_grading": 10}),
    "fem-250x25": ("fem", {"nx": 250, "nxi": 25, "surface_grading": 1, "inlet_grading": 1}),
    "fem-250x25-g10-ig10": ("fem", {"nx": 250, "nxi": 25, "surface_grading": 10, "inlet_grading": 10}),
    "fem-125x50-g10-ig10": ("fem", {"nx": 125, "nxi": 50, "surface_grading": 10, "inlet_grading": 10}),
    "fem-63x100-g10-ig10": ("fem", {"nx": 63, "nxi": 100, "surface_grading": 10, "inlet_grading": 10}),
    "fem-32x100-g10-ig10": ("fem", {"nx": 32, "nxi": 100, "surface_grading": 10, "inlet_grading": 10}),
    "fem-32x50-g10-ig10": ("fem", {"nx": 32, "nxi": 50, "surface_grading": 10, "inlet_grading": 10}),
    "fem-32x75-g10-ig10": ("fem", {"nx": 32, "nxi": 75, "surface_grading": 10, "inlet_grading": 10}),
    "marching-100-g10": ("marching", {"nxi": 100, "surface_grading": 10}),
    "marching-50-g10": ("marching", {"nxi": 50, "surface_grading": 10}),
    "marching-25-g10": ("marching", {"nxi": 25, "surface_grading": 10}),
    "marching-25": ("marching", {"nxi": 25, "surface_grading": 1}),
    "baseline": ("baseline", {}),
}
LABELS = {
    "fem-1000x100": "FEM 1000 x 100 (the paper's resolution, uniform)",
    "fem-250x100-g10-ig10": "FEM 250 x 100, graded 10 in xi and in x",
    "fem-250x50-g10-ig10": "FEM 250 x 50, graded 10 in xi and in x",
    "fem-125x25-g10-ig10": "FEM 125 x 25, graded 10 in xi and in x",
    "fem-250x25": "FEM 250 x 25, uniform",
    "fem-250x25-g10-ig10": "FEM 250 x 25, graded 10 in xi and in x",
    "fem-125x50-g10-ig10": "FEM 125 x 50, graded 10 in xi and in x",
    "fem-63x100-g10-ig10": "FEM 63 x 100, graded 10 in xi and in x",
    "fem-32x100-g10-ig10": "FEM 32 x 100, graded 10 in xi and in x",
    "fem-32x50-g10-ig10": "FEM 32 x 50, graded 10 in xi and in x",
    "fem-32x75-g10-ig10": "FEM 32 x 75, graded 10 in xi and in x",
    "marching-100-g10": "marching nxi 100, graded 10",
    "marching-50-g10": "marching nxi 50, graded 10",
    "marching-25-g10": "marching nxi 25, graded 10",
    "marching-25": "marching nxi 25, uniform",
    "baseline": "baseline, the paper's algorithm (dx = 1, N = 200, uniform)",
}


def run(method: str, numerics: dict, out: Path, case_sets: tuple = ()) -> tuple[float, dict]:
    args = ["run", ROOT / "cases" / "default.yaml", "--method", method, "--out", out, "--force"]
    for kv in case_sets:
        args += ["--set", kv]
    for k, v in numerics.items():
        args += ["--set", f"numerics.{k}={v}"]
    timer = ["/usr/bin/time", "-f", "MAXRSS_KB %M"] if Path("/usr/bin/time").exists() else []
    res = chutefem(args, wrapper=timer)
    s = summary(out)
    rss = [line.split()[1] for line in res.stderr.splitlines() if line.startswith("MAXRSS_KB")]
    s["peak_rss_mb"] = float(rss[-1]) / 1024 if rss else float("nan")  # the whole process, every method
    return res.wall, s


def errors(run_dir: Path, ref: Path) -> dict:
    """The run's difference from the reference at x = 0.1 L .. L (runs/difference.py, compare's table)."""
    r = read_run(ref)
    table, _ = differences(read_run(run_dir), r, float(r.x[-1]))
    return {k: table[k] for k in ("h", "v_avg", "dycom")}


def equal_accuracy_ratios(results: dict) -> list[str]:
    """For each marching row: the cheapest FEM row at least as accurate in h, v_avg and Delta y_com
    (all three), and its wall time over the marching one (measured in the same run)."""
    lines = []
    fems = [(w, n, e) for n, (m, w, e) in results.items() if m == "fem"]
    for name, (method, wall, err) in results.items():
        if method != "marching":
            continue
        ok = sorted((w, n) for w, n, e in fems if all(e[k] <= err[k] for k in ("h", "v_avg", "dycom")))
        if ok:
            w, n = ok[0]
            lines.append(f"- {LABELS[name]}: the cheapest FEM at least as accurate in all three is {LABELS[n]}, "
                         f"{w:.1f} s against {wall:.1f} s: **{w / wall:.2f}x**")
        else:
            lines.append(f"- {LABELS[name]}: no FEM row here is at least as accurate in all three")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(CONFIGS))
    ap.add_argument("--ref", type=Path, default=None, help="default runs/bench_reference[_<sets>]")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    add_arguments(ap, repeat=3, table=None, src=False)
    a = ap.parse_args()
    tag = "".join("_" + kv.replace("=", "-").replace("/", "-") for kv in a.sets)
    a.table = a.table or ROOT / "docs" / "results" / f"equal_accuracy{tag}.md"
    a.ref = a.ref or ROOT / "runs" / f"bench_reference{tag}"
    if not (a.ref / "summary.json").exists():
        print("computing the reference (marching nxi 800, graded 30, rtol 1e-8) ...", flush=True)
        run("marching", {"nxi": 800, "surface_grading": 30, "rtol": 1e-8}, a.ref, tuple(a.sets))
    work = tempfile.TemporaryDirectory(prefix="chutefem_eqacc_")  # the runs' folders, removed at exit
    tmp = Path(work.name)
    print(f"{'configuration':22s} {'unknowns':>9s} {'wall s (median)':>15s} {'peak MB':>8s} "
          f"{'err h':>9s} {'err v_avg':>9s} {'err dycom':>9s}", flush=True)
    rows = ["| configuration | unknowns | wall s | peak MB | error h | error v_avg | error Delta y_com |",
            "|---|---|---|---|---|---|---|"]
    results = {}
    for name in a.only.split(","):
        method, numerics = CONFIGS[name]
        walls = []
        for _ in range(a.repeat if method != "baseline" else 1):
            wall, s = run(method, numerics, tmp / name, tuple(a.sets))
            walls.append(wall)
        e = errors(tmp / name, a.ref)
        mem = s["peak_rss_mb"]
        print(f"{name:22s} {s.get('unknowns') or 0:9d} {median(walls):15.2f} "
              f"{mem:8.0f} {e['h']:9.2e} {e['v_avg']:9.2e} {e['dycom']:9.2e}",
              flush=True)
        results[name] = (method, median(walls), e)
        unknowns = f"{s['unknowns']}" if method == "fem" else f"{s.get('unknowns') or 0} per column"
        rows.append(f"| {LABELS[name]} | {unknowns} | {median(walls):.1f} | {mem:.0f} | {e['h']:.1e} | "
                    f"{e['v_avg']:.1e} | {e['dycom']:.1e} |")
    ratios = equal_accuracy_ratios(results)
    rows += ["", *ratios]
    print("\n".join(ratios))
    write_table(a.table, rows, sys.argv, ROOT, (
        f"Cold starts of `chutefem run` (wall: median of {a.repeat}; the baseline once), peak resident memory of "
        "the process; errors max over x = 100, 250, 500, 1000 against marching nxi 800 graded 30, rtol 1e-8 "
        "(relative for h and v_avg, absolute in d for Delta y_com)."))
    print(f"wrote {a.table}")


if __name__ == "__main__":
    main()
