"""Sweep benchmark: a sweep file (default the paper's theta = 29 deg r x f_T grid, 20 FEM points)
with neighbours' starts (this tree's default), with ``--cold``, and from other source trees
(``--src``, e.g. the tree before the warm starts), interleaved run by run.

Each run is ``chutefem sweep FILE --out TMP [-j N]`` in a child process, timed from outside.
Per source: the median wall time, the Newton iterations summed over the points, the points
that needed the cold strategy after a neighbour's start failed, and the largest difference of
h(L), v_avg(L), Delta y_com(L) and the nodal fields from the first source's results (relative
to max(1, |value|)): warm and cold starts must give the same solution to Newton's tolerance.

    python benchmarks/sweep_bench.py [--repeat 2] [--jobs 1] [--sweep cases/paper/theta29_rho_fT_grid.yaml]
                                     [--src DIR[,DIR...]] [--no-cold] [--fresh-cache]

``--fresh-cache`` gives every run an empty JIT cache (XDG_CACHE_HOME), so that each compiles its
forms from scratch: what a sweep over parameter values never solved before costs (with the
machine's warm cache, a tree that compiles per parameter value looks as fast as one that does not).

Writes the table as Markdown to docs/results/sweep_bench.md (``--table FILE`` writes elsewhere).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from harness import ROOT, add_arguments, chutefem, interleaved, median, sources, summary, write_table

# what the tables' figures depend on (the sweeps' wall times, Newton counts and differences):
# tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py",
)

KEYS = ("h_outlet", "v_avg_outlet", "dycom_outlet")


def run_once(src: Path, sweep: str, out: Path, jobs: int, cold: bool, cache: Path | None = None) -> dict:
    env = None
    if cache is not None:  # an empty JIT cache of its own
        shutil.rmtree(cache, ignore_errors=True)
        env = {"XDG_CACHE_HOME": str(cache)}
    shutil.rmtree(out, ignore_errors=True)
    run = chutefem(["sweep", src / sweep, "--out", out, "-j", str(jobs), *(["--cold"] if cold else [])], src, env=env)
    points = {}
    for s in sorted(out.glob("*/summary.json")):
        d = summary(s.parent)
        kinds = [st["kind"] for st in d["stages"]]
        with np.load(s.parent / "fields.npz") as z:
            fields = {k: z[k] for k in z.files}
        points[s.parent.name] = {"its": d["newton_iterations"], "kinds": kinds, "fields": fields,
                                 **{k: d.get(k) for k in KEYS}}  # a flow scene has no Delta y_com
    return {"wall": run.wall, "points": points}


def difference(a: dict, b: dict) -> float:
    """The largest relative difference between two runs' results, over points, keys and fields."""
    worst = 0.0
    for name, p in a.items():
        q = b[name]
        worst = max([worst] + [abs(p[k] - q[k]) / max(1.0, abs(q[k])) for k in KEYS if q[k] is not None])
        for k, v in p["fields"].items():
            worst = max(worst, float(np.max(np.abs(v - q["fields"][k])) / max(1.0, np.max(np.abs(q["fields"][k])))))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--sweep", default="cases/paper/theta29_rho_fT_grid.yaml")
    ap.add_argument("--no-cold", action="store_true", help="skip this tree's --cold runs")
    ap.add_argument("--fresh-cache", action="store_true", help="every run with an empty JIT cache")
    add_arguments(ap, repeat=2, table=ROOT / "docs" / "results" / "sweep_bench.md")
    a = ap.parse_args()
    trees = sources(a.src)
    variants = [("this tree", ROOT, False)] + ([] if a.no_cold else [("this tree --cold", ROOT, True)])
    variants += [(t.name, t.path, False) for t in trees[1:]]
    work = tempfile.TemporaryDirectory(prefix="chutefem_sweep_bench_")  # the runs' folders, removed at exit
    tmp = Path(work.name)

    def measure(variant, i):
        name, src, cold = variant
        out = run_once(src, a.sweep, tmp / f"{variants.index(variant)}_{i}", a.jobs, cold,
                       tmp / "cache" if a.fresh_cache else None)
        print(f"  {name} run {i + 1}: {out['wall']:.1f} s", flush=True)
        return out

    runs = {v[0]: r for v, r in interleaved(variants, a.repeat, measure).items()}
    first = runs[variants[0][0]][-1]["points"]
    rows = ["| source | points | wall s (median) | Newton its (sum) | points solved cold after a neighbour failed "
            "| largest difference from this tree |", "|---|---|---|---|---|---|"]
    for name, _, _ in variants:
        last = runs[name][-1]["points"]
        med = median(r["wall"] for r in runs[name])
        its = sum(p["its"] for p in last.values())
        fell = sum(1 for p in last.values() if "neighbour" in p["kinds"] and p["kinds"][-1] != "neighbour")
        diff = difference(last, first)
        print(f"{name:>24s}: {len(last)} points, {med:.1f} s (median of {a.repeat}), {its} Newton iterations, "
              f"{fell} fell back, largest difference {diff:.1e}")
        rows.append(f"| {name} | {len(last)} | {med:.1f} | {its} | {fell} | {diff:.1e} |")
    base = median(r["wall"] for r in runs[variants[0][0]])
    for name, _, _ in variants[1:]:
        ratio = median(r["wall"] for r in runs[name]) / base
        print(f"{name} / this tree: {ratio:.2f}x")
        rows.append(f"| {name} / this tree | | {ratio:.2f}x | | | |")
    fresh = ", each with an empty JIT cache (every form compiled in the run)" if a.fresh_cache else ""
    write_table(a.table, rows, sys.argv, ROOT, (
        f"`chutefem sweep {a.sweep} -j {a.jobs}` timed from outside, median of {a.repeat}, variants interleaved "
        f"run by run{fresh}; Newton iterations summed over the points (the last run); differences relative to "
        "max(1, |value|) over h(L), v_avg(L), Delta y_com(L) and the nodal fields."))
    print(f"wrote {a.table}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
