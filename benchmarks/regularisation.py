"""Sensitivity of the published quantities to the regularisation, the shear-rate floor delta.

The model's only regularisation is the shear-rate floor delta in
|gd| -> sqrt(gd^2 + delta^2) (physics.py). The free surface P -> 0 needs none
(mu is evaluated without dividing by P; the logit unknown keeps f in (0, 1);
the inlet f is clipped to [1e-12, 1 - 1e-12] only for its logit). This script
solves the default case with delta, delta/2, delta/4 by both methods and
prints the largest change of each published quantity, as a Markdown table that
it also writes to docs/results/regularisation.md (included by docs/stiff-cases.md).

    python benchmarks/regularisation.py [--case cases/default.yaml] [--table FILE]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from harness import ROOT, chutefem

from chutefem.provenance import table_note
from chutefem.runs.folder import read_run

# what the tables' figures depend on (the profiles' changes with the shear-rate floor): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs",
)

QUANTITIES = ("h", "v_avg", "ycom_H", "ycom_L", "dycom")


def solve(case: Path, method: str, delta: float, out: Path, extra: list[str]) -> dict:
    chutefem(["run", case, "--method", method, "--out", out, "--force",
              "--set", f"numerics.shear_rate_floor={delta}", *extra])
    run = read_run(out)
    return {"profiles": {k: run.profile(k) for k in QUANTITIES}, "summary": run.summary}


def _mesh(m: dict) -> str:
    grading = m.get("surface_grading", 1.0)
    if "nx" in m:
        return f"{m['nx']}x{m['nxi']}" + (f", graded {grading:.3g}/{m.get('inlet_grading', 1.0):.3g}"
                                          if grading != 1.0 or m.get("inlet_grading", 1.0) != 1.0 else "")
    return f"nxi {m.get('nxi')}" + (f", graded {grading:.3g}" if grading != 1.0 else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", type=Path, default=ROOT / "cases" / "default.yaml")
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "regularisation.md")
    a = ap.parse_args()
    note = table_note(sys.argv, ROOT)  # the code measured: the tree as the runs start
    work = tempfile.TemporaryDirectory(prefix="chutefem_reg_")  # the runs' folders, removed at exit
    tmp = Path(work.name)
    deltas = (1e-6, 5e-7, 2.5e-7)
    lines = ["| method | delta | " + " | ".join(f"max change {q}" for q in QUANTITIES) + " | f_min | f_max |",
             "|---|---|" + "---|" * (len(QUANTITIES) + 2)]
    print("\n".join(lines), flush=True)
    methods = (("fem", []), ("marching", ["--set", "numerics.nxi=50", "--set", "numerics.surface_grading=30"]))
    for method, extra in methods:
        runs = [solve(a.case, method, d, tmp / f"{method}_{i}", extra) for i, d in enumerate(deltas)]
        for d, run in zip(deltas, runs):
            base = runs[0]["profiles"]
            ch = [np.max(np.abs(run["profiles"][q] - base[q])) / (np.max(np.abs(base[q])) if q in ("h", "v_avg") else 1)
                  for q in QUANTITIES]
            s = run["summary"]
            label = f"{method} {_mesh(s.get('mesh') or {})}"
            lines.append(f"| {label} | {d:g} | " + " | ".join(f"{c:.1e}" for c in ch)
                         + f" | {s['f_min']:.2e} | {s['f_max']:.4f} |")
            print(lines[-1], flush=True)
    a.table.parent.mkdir(parents=True, exist_ok=True)
    a.table.write_text(note + " Largest change of each profile over x against delta = 1e-6; relative for h and v_avg, "
                       "absolute (in d) for y_com and Delta y_com.\n\n" + "\n".join(lines) + "\n")
    print(f"wrote {a.table}")


if __name__ == "__main__":
    main()
