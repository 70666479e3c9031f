"""FEM benchmark: the coupled case r = 2, theta = 25 deg, h0 = 25, linear inlet (mean 5),
f0 = 0.5, L = 1000 at 250x25, 500x50 and 1000x100 cells, on 1 and 2 MPI ranks.

Each run is a cold start of the command line (`chutefem run`, forms cached by
dolfinx's JIT cache after the first run), timed from outside; unknowns,
Newton iterations and peak memory come from summary.json. Prints medians of
--repeat runs and the 2-rank speed-up measured in the same session.

    python benchmarks/fem_bench.py [--repeat 3] [--levels 250x25,500x50,1000x100] [--ranks 1,2]
                                   [--src DIR[,DIR...]]

--src runs the command from other source trees as well (e.g. an exported older
commit: git archive <commit> | tar -x -C DIR), interleaved run by run with
this one, so that before/after medians come from the same session on a shared
machine.

Writes the table as Markdown to docs/results/fem_bench.md (included by
docs/benchmarks.md; ``--table FILE`` writes elsewhere).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from harness import ROOT, Source, add_arguments, chutefem, interleaved, median, sources, summary, write_table

# what the tables' figures depend on (the FEM runs' wall times, Newton counts and memory): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py",
)

def run_once(nx: int, nxi: int, ranks: int, out: Path, src: Source) -> dict:
    run = chutefem(["run", src.path / "cases" / "default.yaml", "--set", f"numerics.nx={nx}",
                    "--set", f"numerics.nxi={nxi}", "--set", "numerics.surface_grading=1",
                    "--set", "numerics.inlet_grading=1", "--out", out, "--force"], src, ranks=ranks)
    s = summary(out)
    return {"wall": run.wall, "unknowns": s["unknowns"], "its": s["newton_iterations"],
            "mem": s["peak_memory_mb"], "h_out": s["h_outlet"], "dycom_out": s["dycom_outlet"],
            "flux_error": s["flux_error"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="250x25,500x50,1000x100")
    ap.add_argument("--ranks", default="1,2")
    add_arguments(ap, repeat=3, table=ROOT / "docs" / "results" / "fem_bench.md")
    a = ap.parse_args()
    srcs = sources(a.src)
    work = tempfile.TemporaryDirectory(prefix="chutefem_bench_")  # the runs' folders, removed at exit
    tmp = Path(work.name)
    print(f"{'source':>24s} {'mesh':>9s} {'ranks':>5s} {'unknowns':>9s} {'newton':>6s} {'wall s (median)':>16s} "
          f"{'peak MB':>8s} {'h(L)':>18s} {'dycom(L)':>18s} {'flux_error':>10s}")
    medians = {}
    rows = ["| source | mesh | ranks | unknowns | Newton its | wall s (median) | peak MB |",
            "|---|---|---|---|---|---|---|"]
    for level in a.levels.split(","):
        nx, nxi = map(int, level.split("x"))
        for ranks in map(int, a.ranks.split(",")):
            runs = interleaved(srcs, a.repeat, lambda src, i, nx=nx, nxi=nxi, ranks=ranks, level=level: run_once(
                nx, nxi, ranks, tmp / f"{level}_{ranks}_{srcs.index(src)}", src))
            for src in srcs:
                med = median(r["wall"] for r in runs[src])
                medians[(src.name, level, ranks)] = med
                r, mem = runs[src][-1], max(x["mem"] for x in runs[src])
                print(f"{src.name:>24s} {level:>9s} {ranks:5d} {r['unknowns']:9d} {r['its']:6d} {med:16.2f} "
                      f"{mem:8.0f} {r['h_out']:18.12f} {r['dycom_out']:18.12f} {r['flux_error']:10.1e}", flush=True)
                rows.append(f"| {src.name} | {level} | {ranks} | {r['unknowns']} | {r['its']} | {med:.1f} "
                            f"| {mem:.0f} |")
    for src in srcs:
        for level in a.levels.split(","):
            if (src.name, level, 1) in medians and (src.name, level, 2) in medians:
                speedup = medians[(src.name, level, 1)] / medians[(src.name, level, 2)]
                print(f"{src.name}: speed-up 2 ranks vs 1 on {level}: {speedup:.2f}x")
                rows.append(f"| {src.name} | {level} | 2 vs 1 | | | speed-up {speedup:.2f}x | |")
    write_table(a.table, rows, sys.argv, ROOT, (
        f"The default case on the paper's uniform meshes; cold starts of `chutefem run`, median of {a.repeat}; "
        "peak memory from summary.json (the sum over ranks); sources interleaved run by run."))
    print(f"wrote {a.table}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
