"""The finest FEM-marching comparison of docs/verification.md: `chutefem compare` far above CI resolution.

Two runs of `chutefem compare cases/default.yaml` (each solves the FEM and the marching solver
on the same case, then tabulates their differences, runs/compare.py):

- the paper's transport: FEM 500 x 400 (box scheme), marching nxi 400, cells graded 10 towards
  the surface and (FEM) 100 towards the inlet, marching rtol 1e-8;
- the conservative transport: FEM 250 x 400 on the same grading, against the same marching nxi.

Writes docs/results/finest_compare.md: the differences at the stations 0.1 L .. L (max relative
for h and v_avg, max absolute for y_com, Delta y_com and the u and f fields) and over the whole
chute, with each run's unknowns and wall time. About 6 min and 3 GB on one core.

    python benchmarks/finest_compare.py [--table FILE]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from chutefem.provenance import table_note

# what the table's figures depend on (both solvers' solutions and compare's table): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs",
)

FINE = ["numerics.nxi=400", "numerics.surface_grading=10", "numerics.inlet_grading=100", "numerics.rtol=1e-8"]
RUNS = {
    "paper transport, FEM 500 x 400": ["numerics.nx=500", *FINE],
    "conservative transport, FEM 250 x 400": ["numerics.nx=250", "model.transport=conservative", *FINE],
}
KEYS = ("h", "v_avg", "ycom_H", "ycom_L", "dycom")


def compare(overrides: list[str], work: Path) -> dict:
    """compare.json of one `chutefem compare` of the default case run in ``work``."""
    cmd = [sys.executable, "-m", "chutefem.cli", "compare", str(ROOT / "cases" / "default.yaml")]
    for o in overrides:
        cmd += ["--set", o]
    res = subprocess.run(cmd, cwd=work, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"chutefem compare {' '.join(overrides)} failed (exit {res.returncode}):\n"
                         f"{res.stderr[-3000:]}")
    return json.loads(next(work.glob("runs/*/compare*/compare.json")).read_text())


def rows(reports: dict[str, dict]) -> list[str]:
    head = ("| run | where | h | v_avg | y_com,H [d] | y_com,L [d] | Delta y_com [d] | u (fields) | f (fields) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for label, rep in reports.items():
        d, w = rep["differences"], rep["differences_whole_chute"]
        fields = {k: max((v for s, v in d.items() if s.startswith(f"{k}@")), default=None) for k in ("u", "f")}
        cells = [f"{d[k]:.2g}" for k in KEYS] + [f"{fields['u']:.2g}", f"{fields['f']:.2g}"]
        lines.append(f"| {label} | stations 0.1 L .. L | " + " | ".join(cells) + " |")
        lines.append("| | whole chute | " + " | ".join(f"{w[f'{k}_all_x']:.2g}" for k in KEYS) + " | | |")
        res, wall = rep["resolution"], rep["wall_time_s"]
        fem, march = res["fem"], res["marching"]
        lines.append(f"| | runs | FEM {fem['nx']} x {fem['nxi']}, {wall['fem']:.0f} s | marching nxi {march['nxi']}, "
                     f"{wall['marching']:.0f} s | | | | | |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "finest_compare.md")
    a = ap.parse_args()
    note = table_note(sys.argv, ROOT)  # the code measured: the tree as the runs start
    reports = {}
    for label, overrides in RUNS.items():
        with tempfile.TemporaryDirectory(prefix="chutefem_finest_") as tmp:
            reports[label] = compare(overrides, Path(tmp))
        print(label, json.dumps(reports[label]["differences"]), flush=True)
    lines = rows(reports)
    a.table.parent.mkdir(parents=True, exist_ok=True)
    a.table.write_text(note + " `chutefem compare cases/default.yaml` with " + "; ".join(
        f"{label}: `--set {' --set '.join(o)}`" for label, o in RUNS.items()) + ". Max relative differences for h "
        "and v_avg, max absolute for the rest (the fields at the four stations); wall times from each run's "
        "summary.json.\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
