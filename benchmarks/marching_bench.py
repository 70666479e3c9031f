"""Benchmark: marching solver vs the paper's algorithm (``--method baseline``) on one case.

Case: coupled, r = 2, theta = 29 deg, L = 1000, h0 = 25, linear inlet of mean 5,
f0 = 0.5 (``loading.load_case(None, ["chute.theta_deg=29"])``). Prints wall time
and the outlet values h, v_avg, Delta y_com with their errors against a fine
marching reference (nxi and rtol below). The baseline (dx = 1, N_y = 200,
h by increments) is run once; pass --skip-baseline to leave it out. Prints the table
and writes it as Markdown to docs/results/marching_bench.md (included by
docs/benchmarks.md; ``--table FILE`` writes elsewhere).

    python benchmarks/marching_bench.py [--skip-baseline] [--ref-n 800] [--ref-grading 30]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from harness import ROOT, write_table

from chutefem.loading import load_case
from chutefem.marching.baseline import BaselineMarcher, baseline_profiles
from chutefem.marching.solve import column_profiles, march

# what the tables' figures depend on (the marching and baseline outlets, errors and wall times):
# tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/marching",
)

QUIET = lambda *a: None


def outlet(c):
    return float(c.h[-1]), float(c.v_avg[-1]), float(c.dycom[-1]), float(abs(c.q / c.q[0] - 1).max())


def run_marching(case, n, rtol, grading=1.0):
    t = time.perf_counter()
    pb, res = march(case, log=QUIET, n=n, dx=None, rtol=rtol, grading=grading)
    wall = time.perf_counter() - t
    c = column_profiles(pb.column, res.x, res.z)
    return wall, outlet(c), f"steps {res.steps}, Newton its {res.newton_iterations}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-baseline", action="store_true")
    ap.add_argument("--ref-n", type=int, default=800)
    ap.add_argument("--ref-grading", type=float, default=30.0)
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "marching_bench.md")
    args = ap.parse_args()
    case = load_case(None, ["chute.theta_deg=29"])
    rows = []
    wall, ref, info = run_marching(case, args.ref_n, 1e-9, args.ref_grading)
    rows.append((f"reference marching N={args.ref_n} rtol=1e-9", wall, ref, info))
    for n, g, rtol in [(25, 1, 1e-6), (100, 1, 1e-6), (25, 30, 1e-6), (50, 30, 1e-6), (100, 30, 1e-6),
                       (200, 30, 1e-6), (200, 30, 1e-8)]:
        wall, val, info = run_marching(case, n, rtol, g)
        rows.append((f"marching N={n} grading={g} rtol={rtol:g}", wall, val, info))
    if not args.skip_baseline:
        pm = BaselineMarcher(case, QUIET)
        t = time.perf_counter()
        xs, H, U, F = pm.run()
        wall = time.perf_counter() - t
        c = baseline_profiles(pm, xs, H, U, F)
        rows.append(("baseline (the paper's algorithm) dx=1 N=200", wall, outlet(c),
                     f"h trials {pm.trials}, Newton its {pm.newton_iterations}"))
    print("case: coupled r=2, theta=29, L=1000, h0=25, linear inlet mean 5, f0=0.5")
    print(f"{'method':44s} {'wall s':>8s} {'h(L)':>10s} {'err':>9s} {'v_avg(L)':>10s} {'err':>9s} "
          f"{'dycom(L)':>10s} {'err':>9s} {'flux err':>9s}  work")
    table = ["| method | wall s | h(L) | error | v_avg(L) | error | Delta y_com(L) | error | flux error | work |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, wall, (h, v, dy, fe), info in rows:
        print(f"{name:44s} {wall:8.2f} {h:10.6f} {h - ref[0]:9.2e} {v:10.6f} {v - ref[1]:9.2e} "
              f"{dy:10.6f} {dy - ref[2]:9.2e} {fe:9.1e}  {info}")
        table.append(f"| {name} | {wall:.2f} | {h:.6f} | {h - ref[0]:.1e} | {v:.6f} | {v - ref[1]:.1e} | {dy:.6f} | "
                     f"{dy - ref[2]:.1e} | {fe:.1e} | {info} |")
    write_table(args.table, table, sys.argv, ROOT, (
        "Case: coupled, r = 2, theta = 29 deg, L = 1000, h0 = 25, linear inlet of mean 5, f0 = 0.5; outlet values "
        "and their signed errors against the reference (the first row); in-process, wall times of one run each."))
    print(f"wrote {args.table}")


if __name__ == "__main__":
    main()
