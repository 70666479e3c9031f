"""Cost of mixtures of N species: the FEM (and the marching solver) on the default case's chute and mesh
for the binary (cases/default.yaml), the ternary (cases/ternary.yaml) and a quaternary and a quinary
built on it (--set material.species=...), N = 2 .. 5.

Every run is `chutefem run` as a user runs it, timed from outside; each case is run once first to fill
dolfinx's JIT cache (a new form compiles once), then --repeat times, interleaved case by case so that
a change of load on a shared machine hits every case alike. Reported: unknowns, Newton iterations, the
FEM solve's own wall time (summary.json wall_time_s: the marching start and the Newton solves), the
command's wall time (imports, the cross-check's marching solve when it is not the start's, outputs),
peak memory, and the ratio of each to the binary's, medians.

    python benchmarks/mixture_bench.py [--repeat 3] [--methods fem,marching] [--cases 2,3,4,5]

Writes docs/results/mixture_bench.md (included by docs/benchmarks.md; --table FILE writes elsewhere).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from harness import ROOT, chutefem, median, summary, write_table

# what the table's figures depend on (both solvers' wall times): tests/test_results_current.py fails when one
# of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py",
)

QUATERNARY = ["--set", "material.species=[{name: glass, density: 1.0}, {name: alumina, density: 1.6}, "
              "{name: zirconia, density: 2.4}, {name: steel, density: 3.1}]",
              "--set", "inlet.concentration.values={glass: 0.25, alumina: 0.25, zirconia: 0.25, steel: 0.25}"]
QUINARY = ["--set", "material.species=[{name: glass, density: 1.0}, {name: alumina, density: 1.6}, "
           "{name: zirconia, density: 2.4}, {name: steel, density: 3.1}, {name: bronze, density: 3.5}]",
           "--set", "inlet.concentration.values={glass: 0.2, alumina: 0.2, zirconia: 0.2, steel: 0.2, bronze: 0.2}"]
CASES = {2: ("binary (cases/default.yaml)", "default.yaml", []),
         3: ("ternary (cases/ternary.yaml)", "ternary.yaml", []),
         4: ("quaternary (densities 1, 1.6, 2.4, 3.1)", "ternary.yaml", QUATERNARY),
         5: ("quinary (densities 1, 1.6, 2.4, 3.1, 3.5)", "ternary.yaml", QUINARY)}


def run_once(n: int, method: str, out: Path) -> dict:
    _, case, overrides = CASES[n]
    run = chutefem(["run", ROOT / "cases" / case, "--method", method, *overrides, "--out", out, "--force"])
    s = summary(out)
    return {"command": run.wall, "solve": s["wall_time_s"], "unknowns": s["unknowns"], "its": s["newton_iterations"],
            "mem": s.get("peak_memory_mb"), "h_out": s["h_outlet"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--methods", default="fem,marching")
    ap.add_argument("--cases", default="2,3,4,5")
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "mixture_bench.md")
    a = ap.parse_args()
    ns = [int(n) for n in a.cases.split(",")]
    work = tempfile.TemporaryDirectory(prefix="chutefem_mixture_bench_")  # the runs' folders, removed at exit
    tmp = Path(work.name)
    rows = ["| method | mixture | N | unknowns | Newton its | solve s | ratio | command s | ratio | peak MB |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for method in a.methods.split(","):
        for n in ns:  # the JIT cache, and a first look
            run_once(n, method, tmp / f"{method}_{n}_warm")
        runs = {n: [] for n in ns}
        for k in range(a.repeat):
            for n in ns:
                runs[n].append(run_once(n, method, tmp / f"{method}_{n}_{k}"))
        med = {n: {key: median(r[key] for r in runs[n]) for key in ("solve", "command")} for n in ns}
        base = med[ns[0]]
        for n in ns:
            r = runs[n][-1]
            mem = max((x["mem"] for x in runs[n] if x["mem"] is not None), default=None)
            line = (f"| {method} | {CASES[n][0]} | {n} | {r['unknowns']} | {r['its']} | {med[n]['solve']:.1f} | "
                    f"{med[n]['solve'] / base['solve']:.2f} | {med[n]['command']:.1f} | "
                    f"{med[n]['command'] / base['command']:.2f} | {'' if mem is None else f'{mem:.0f}'} |")
            print(line, flush=True)
            rows.append(line)
    write_table(a.table, rows, sys.argv, ROOT, (
        f"The default case's chute and mesh (FEM 125 x 50 graded 10/10; marching nxi 50, adaptive steps) for "
        f"N = {', '.join(map(str, ns))} species; `chutefem run` timed from outside, median of {a.repeat} runs "
        "interleaved case by case after one run that fills the JIT cache; ratios to the binary's medians; "
        "solve s is summary.json's wall_time_s (the FEM's includes its marching start)."))
    print(f"wrote {a.table}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
