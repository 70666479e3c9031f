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
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from chutefem.provenance import write_table

# what the tables' figures depend on (the sweeps' wall times, Newton counts and differences):
# tests/test_results_current.py
# fails when a table is older than the last commit that changed one of these
MEASURES = (
    "chutefem/fem",
    "chutefem/marching",
    "chutefem/model",
    "chutefem/case_model.py",
    "chutefem/grids.py",
    "chutefem/schema.py",
    "chutefem/tables.py",
    "chutefem/runs",
    "chutefem/cli.py",
)

KEYS = ("h_outlet", "v_avg_outlet", "dycom_outlet")


def run_once(src: Path, sweep: str, out: Path, jobs: int, cold: bool, cache: Path | None = None) -> dict:
    cmd = [sys.executable, "-m", "chutefem.cli", "sweep", str(src / sweep), "--out", str(out), "-j", str(jobs)]
    cmd += ["--cold"] if cold else []
    others = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and Path(p).resolve() != ROOT]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(src), *others]))
    if cache is not None:  # an empty JIT cache of its own
        shutil.rmtree(cache, ignore_errors=True)
        env["XDG_CACHE_HOME"] = str(cache)
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=src, env=env)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"sweep failed ({' '.join(cmd)}):\n{res.stderr[-2000:]}")
    points = {}
    for s in sorted(out.glob("*/summary.json")):
        d = json.loads(s.read_text())
        kinds = [st["kind"] for st in d["stages"]]
        with np.load(s.parent / "fields.npz") as z:
            fields = {k: z[k] for k in z.files}
        points[s.parent.name] = {"its": d["newton_iterations"], "kinds": kinds, "fields": fields,
                                 **{k: d.get(k) for k in KEYS}}  # a flow scene has no Delta y_com
    return {"wall": wall, "points": points}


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
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--sweep", default="cases/paper/theta29_rho_fT_grid.yaml")
    ap.add_argument("--src", default="", help="other source trees to time alongside this one (comma-separated)")
    ap.add_argument("--no-cold", action="store_true", help="skip this tree's --cold runs")
    ap.add_argument("--fresh-cache", action="store_true", help="every run with an empty JIT cache")
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "sweep_bench.md")
    a = ap.parse_args()
    variants = [("this tree", ROOT, False)] + ([] if a.no_cold else [("this tree --cold", ROOT, True)])
    variants += [(Path(p).resolve().name, Path(p).resolve(), False) for p in a.src.split(",") if p]
    tmp = Path(tempfile.mkdtemp(prefix="chutefem_sweep_bench_"))
    runs: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
    for i in range(a.repeat):  # interleaved: load changes hit every variant alike
        for k, (name, src, cold) in enumerate(variants):
            cache = tmp / "cache" if a.fresh_cache else None
            runs[name].append(run_once(src, a.sweep, tmp / f"{k}_{i}", a.jobs, cold, cache))
            print(f"  {name} run {i + 1}: {runs[name][-1]['wall']:.1f} s", flush=True)
    first = runs[variants[0][0]][-1]["points"]
    rows = ["| source | points | wall s (median) | Newton its (sum) | points solved cold after a neighbour failed "
            "| largest difference from this tree |", "|---|---|---|---|---|---|"]
    for name, _, _ in variants:
        last = runs[name][-1]["points"]
        med = statistics.median(r["wall"] for r in runs[name])
        its = sum(p["its"] for p in last.values())
        fell = sum(1 for p in last.values() if "neighbour" in p["kinds"] and p["kinds"][-1] != "neighbour")
        diff = difference(last, first)
        print(f"{name:>24s}: {len(last)} points, {med:.1f} s (median of {a.repeat}), {its} Newton iterations, "
              f"{fell} fell back, largest difference {diff:.1e}")
        rows.append(f"| {name} | {len(last)} | {med:.1f} | {its} | {fell} | {diff:.1e} |")
    base = statistics.median(r["wall"] for r in runs[variants[0][0]])
    for name, _, _ in variants[1:]:
        ratio = statistics.median(r["wall"] for r in runs[name]) / base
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
