"""Convergence in nxi under the receding surface: the FEM's two species schemes and the marching solver.

The default case (coupled r = 2, 25 deg, L = 1000) on cells graded 10 towards the surface (and,
for the FEM, 10 towards the inlet) at a fixed nx = 250, nxi doubled from 25 to 400: the FEM's
box scheme (the default), its logit-Galerkin form (``numerics.species_scheme: galerkin``) and
the marching solver, each against one marching reference (nxi 800 graded 30, rtol 1e-8).
Errors at the stations x = 0.1 L, 0.25 L, 0.5 L, L (as `chutefem compare`): the largest
relative error of h and the largest absolute error of Delta y_com, observed orders in brackets;
Newton iterations and the wall time of each solve (in process, one run each: indicative). A
level whose solve fails is listed with its cause.

    python benchmarks/nxi_ladder.py [--levels 25,50,100,200,400] [--table FILE]

Writes docs/results/nxi_ladder.md (included by docs/accuracy-and-cost.md). About 5 min.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from chutefem.errors import ChutefemError
from chutefem.loading import load_case
from chutefem.provenance import table_note
from chutefem.runs.dispatch import quiet, solve

# what the table's figures depend on (the FEM's and the marching solver's errors and work):
# tests/test_results_current.py fails when one of these changed after the table was written ("@case": results_manifest)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs/dispatch.py", "chutefem/solution.py",
)

STATIONS = np.array([0.1, 0.25, 0.5, 1.0])
GRADED = ["numerics.surface_grading=10", "numerics.inlet_grading=10"]
SERIES = {  # label -> (method, overrides)
    "FEM, box scheme (the default)": ("fem", ["numerics.nx=250", *GRADED]),
    "FEM, logit Galerkin": ("fem", ["numerics.nx=250", "numerics.species_scheme=galerkin", *GRADED]),
    "marching, graded 10": ("marching", ["numerics.surface_grading=10", "numerics.rtol=1e-8"]),
}
REFERENCE = ["numerics.nxi=800", "numerics.surface_grading=30", "numerics.rtol=1e-8"]


def errors(sol, ref) -> tuple[float, float]:
    """(max relative h error, max absolute Delta y_com error) at the stations."""
    x = STATIONS * sol.x[-1]
    h = np.max(np.abs(sol.profile("h", x) / ref.profile("h", x) - 1.0))
    return float(h), float(np.max(np.abs(sol.profile("dycom", x) - ref.profile("dycom", x))))


def level(method: str, overrides: list[str], nxi: int, ref) -> dict:
    case = load_case(None, [*overrides, f"numerics.nxi={nxi}"])
    t = time.perf_counter()
    try:
        sol = solve(case, method, log=quiet)
    except ChutefemError as exc:
        return {"nxi": nxi, "failed": " ".join(str(exc).split())[:120]}
    wall = time.perf_counter() - t
    eh, ey = errors(sol, ref)
    return {"nxi": nxi, "h": eh, "dycom": ey, "newton": sol.stats.get("newton_iterations"), "wall": wall}


def with_orders(rows: list[dict], key: str, spec: str) -> list[str]:
    cells, last = [], None
    for r in rows:
        if "failed" in r:
            cells.append("-")
            last = None
            continue
        order = f" ({math.log2(last / r[key]):.2f})" if last else ""
        cells.append(f"{r[key]:{spec}}{order}")
        last = r[key]
    return cells


def table(series: dict[str, list[dict]]) -> list[str]:
    lines = ["| series | nxi | error h | error Delta y_com [d] | Newton its | wall [s] |", "|---|---|---|---|---|---|"]
    for label, rows in series.items():
        hs, ys = with_orders(rows, "h", ".2e"), with_orders(rows, "dycom", ".2e")
        for r, eh, ey in zip(rows, hs, ys):
            if "failed" in r:
                lines.append(f"| {label} | {r['nxi']} | no solution: {r['failed']} | | | |")
            else:
                lines.append(f"| {label} | {r['nxi']} | {eh} | {ey} | {r['newton']} | {r['wall']:.1f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="25,50,100,200,400")
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "nxi_ladder.md")
    a = ap.parse_args()
    note = table_note(sys.argv, ROOT)  # the code measured: the tree as the runs start
    levels = [int(n) for n in a.levels.split(",")]
    ref = solve(load_case(None, REFERENCE), "marching", log=quiet)
    series = {}
    for label, (method, overrides) in SERIES.items():
        series[label] = [level(method, overrides, n, ref) for n in levels]
        print(label, series[label], flush=True)
    lines = table(series)
    a.table.parent.mkdir(parents=True, exist_ok=True)
    a.table.write_text(note + " Default case, nx = 250 (FEM), cells graded 10 towards the surface (FEM: and 10 towards "
                       "the inlet); errors at x = 0.1 L, 0.25 L, 0.5 L, L against marching nxi 800 graded 30, rtol "
                       "1e-8 (relative for h, absolute for Delta y_com); observed orders in brackets; in-process "
                       "wall times of one run each.\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {a.table}")


if __name__ == "__main__":
    main()
