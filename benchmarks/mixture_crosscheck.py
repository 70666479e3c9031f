"""FEM against marching on mixtures of three species: the ternary case (cases/ternary.yaml) and the
points of the composition sweep (cases/paper/ternary_compositions.yaml), each at the FEM's default
mesh (125 x 50 graded 10/10: the cross-check's paper class) and at the CI class (100 x 20 graded 10/10).

Each is `chutefem run` by the FEM with its built-in cross-check (runs/crosscheck.py: the marching
solution on the same cells across the layer); the table is that record's, the largest difference over
the stations x = 0.1 L, 0.25 L, 0.5 L and L: h and v_avg relative, Delta y_com and every species'
y_com absolute (d), and whether it lies within the bounds documented for the mesh's class.

    python benchmarks/mixture_crosscheck.py [--meshes default,ci]

Writes docs/results/mixture_crosscheck.md (included by docs/verification.md; --table FILE writes
elsewhere).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from harness import ROOT, chutefem, summary, write_table

from chutefem.runs.sweep import load_sweep

# what the table's figures depend on (both solvers' solutions and the cross-check's record):
# tests/test_results_current.py fails when one of these changed after the table was written ("@case": results_manifest)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs",
)

MESHES = {"default": ("125 x 50 graded 10/10", []),
          "ci": ("100 x 20 graded 10/10", ["--set", "numerics.nx=100", "--set", "numerics.nxi=20"])}
SWEEP = ROOT / "cases" / "paper" / "ternary_compositions.yaml"


def cases() -> list[tuple[str, list[str]]]:
    """(label, --set overrides of cases/ternary.yaml) of the ternary and of every sweep point."""
    spec, _, _, points = load_sweep(SWEEP)
    out = [("ternary.yaml, L = 1000", [])]
    for _, assignment, _ in points:
        values = assignment["inlet.concentration.values"]
        label = "sweep " + ", ".join(f"{k} {v:g}" for k, v in values.items()) + f", L = {spec.set['chute.length']:g}"
        sets = [f"inlet.concentration.values={json.dumps(values)}", *(f"{k}={v}" for k, v in spec.set.items())]
        out.append((label, [a for s in sets for a in ("--set", s)]))
    return out


def difference(overrides: list[str], mesh: list[str], out: Path) -> dict:
    chutefem(["run", ROOT / "cases" / "ternary.yaml", *overrides, *mesh, "--out", out, "--force"])
    return summary(out)["marching_difference"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", default="default,ci")
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "mixture_crosscheck.md")
    a = ap.parse_args()
    work = tempfile.TemporaryDirectory(prefix="chutefem_mixture_crosscheck_")  # the runs' folders, removed at exit
    tmp = Path(work.name)
    rows = ["| case | FEM mesh | h | v_avg | Δy_com [d] | y_com glass [d] | alumina [d] | steel [d] | class bounds |",
            "|---|---|---|---|---|---|---|---|---|"]
    for k, (label, overrides) in enumerate(cases()):
        for mesh in a.meshes.split(","):
            name, sets = MESHES[mesh]
            rec = difference(overrides, sets, tmp / f"{k}_{mesh}")
            d = rec["differences"]
            within = "within" if rec.get("within_bounds") else ("beyond" if rec.get("resolution_class") else "no class")
            line = (f"| {label} | {name} | {d['h']:.1e} | {d['v_avg']:.1e} | {d['dycom']:.3f} | "
                    f"{d['ycom_glass']:.3f} | {d['ycom_alumina']:.3f} | {d['ycom_steel']:.3f} | {within} |")
            print(line, flush=True)
            rows.append(line)
    write_table(a.table, rows, sys.argv, ROOT, (
        "The FEM's built-in cross-check (the marching solution on the same cells across the layer) on the ternary "
        "case and the composition sweep's points: the largest difference over x = 0.1 L, 0.25 L, 0.5 L and L, h and "
        "v_avg relative, the centres of mass absolute; class bounds: runs/crosscheck.py's for the mesh's class."))
    print(f"wrote {a.table}")


if __name__ == "__main__":
    main()
