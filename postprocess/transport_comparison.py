"""What the paper's simplification costs: `transport: paper` against `transport: conservative`.

    python postprocess/transport_comparison.py [--method marching|fem] [--length 40000] [--nxi 50]
                                               [--out postprocess/figures] [--tables docs/results]
                                               [--runs runs/transport]

Cases (the model's defaults, h0 = 25, linear inlet mean 5, f0 = 0.5): r in {1.5, 2, 2.7} at 29 deg
and r = 2 at 25 and 31 deg, each with both transports on a chute long enough for segregation to
develop. Runs are reused when their summary.json exists (delete the runs folder to redo them).

Writes transport_comparison.png (h, v_avg and Delta y_com against x, solid paper, dashed
conservative) into --out, and transport_comparison.csv and transport_comparison.md (the table
docs/model.md includes: h, v_avg, Delta y_com at the outlet, L_flow, L_seg, the heavy-flux drift)
into --tables.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from chutefem.loading import load_case
from chutefem.provenance import table_note
from chutefem.runs.dispatch import run_case
from chutefem.runs.folder import read_run

# what the tables' figures depend on (the two transports' outlets and lengths): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/marching", "chutefem/fem", "chutefem/runs",
)

CASES = [(1.5, 29.0), (2.0, 29.0), (2.7, 29.0), (2.0, 25.0), (2.0, 31.0)]
TRANSPORTS = ("paper", "conservative")
KEYS = ("h_outlet", "v_avg_outlet", "dycom_outlet", "L_flow", "L_seg", "species_flux_drift",
        "species_flux_outlet_change", "flux_error", "volume_flux_error")


def solve(r, theta, transport, a, runs: Path) -> Path:
    out = runs / f"r{r:g}_theta{theta:g}_{transport}_{a.method}"
    if not (out / "summary.json").exists():
        sets = [f"material.density_ratio={r}", f"chute.theta_deg={theta}", f"chute.length={a.length}",
                f"model.transport={transport}", f"numerics.nxi={a.nxi}", f"numerics.surface_grading={a.grading}",
                f"numerics.nx={a.nx}", f"numerics.inlet_grading={a.inlet_grading}",
                f"name=r{r:g}_theta{theta:g}_{transport}"]
        run_case(load_case(None, sets), a.method, out, force=True, log=lambda *x, **k: None)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", default="marching", choices=["marching", "fem"])
    ap.add_argument("--length", type=float, default=40000.0)
    ap.add_argument("--nxi", type=int, default=50)
    ap.add_argument("--nx", type=int, default=500, help="FEM cells along the chute")
    ap.add_argument("--grading", type=float, default=10.0)
    ap.add_argument("--inlet-grading", type=float, default=1.0, help="FEM: numerics.inlet_grading")
    ap.add_argument("--out", type=Path, default=HERE / "figures")
    ap.add_argument("--tables", type=Path, default=ROOT / "docs" / "results")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "transport")
    a = ap.parse_args()
    stamp = table_note(sys.argv, ROOT)  # the code measured: the tree as the runs start
    a.out.mkdir(parents=True, exist_ok=True)
    a.tables.mkdir(parents=True, exist_ok=True)
    rows = []
    fig, ax = plt.subplots(3, 1, figsize=(7.5, 9), sharex=True)
    for k, (r, theta) in enumerate(CASES):
        color = f"C{k}"
        for transport, ls in zip(TRANSPORTS, ("-", "--")):
            d = solve(r, theta, transport, a, a.runs)
            run = read_run(d)
            s, p = run.summary, run.profiles.columns()
            label = f"r = {r:g}, {theta:g} deg" if transport == "paper" else None
            for axis, key in zip(ax, ("h", "v_avg", "dycom")):
                axis.plot(p["x"], p[key], ls, color=color, lw=1.2, label=label)
            rows.append({"r": r, "theta_deg": theta, "transport": transport, **{q: s.get(q) for q in KEYS},
                         "L_seg_reason": s.get("L_seg_reason", "")})
    for axis, lab in zip(ax, ("h / d", "v_avg / sqrt(g d)", "Delta y_com / d")):
        axis.set_ylabel(lab)
        axis.grid(alpha=0.3)
    ax[-1].set_xlabel("x / d")
    ax[0].legend(fontsize=8, ncol=2, title="solid: paper, dashed: conservative", title_fontsize=8)
    fig.suptitle(f"transport: paper vs conservative ({a.method}, nxi {a.nxi}, grading {a.grading:g})", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out / "transport_comparison.png", dpi=120)
    with open(a.tables / "transport_comparison.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    def fmt(v, spec):
        return "null" if v is None else format(v, spec)

    lines = ["| r | theta | transport | h(L) | v_avg(L) | Delta y_com(L) | L_flow | L_seg | heavy-flux drift |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['r']:g} | {row['theta_deg']:g} | {row['transport']} | {fmt(row['h_outlet'], '.4f')} | "
                     f"{fmt(row['v_avg_outlet'], '.4f')} | {fmt(row['dycom_outlet'], '.3f')} | "
                     f"{fmt(row['L_flow'], '.0f')} | {fmt(row['L_seg'], '.0f')} | "
                     f"{fmt(row['species_flux_outlet_change'], '+.2e')} |")
    note = stamp + (
        f" Method {a.method}, nxi {a.nxi} graded {a.grading:g}, L = {a.length:g}; h0 = 25, linear inlet mean 5, "
        "f0 = 0.5, c = 3, a = 0. The heavy-flux drift is the outlet change q_H(L)/q_H(0) - 1.")
    (a.tables / "transport_comparison.md").write_text(note + "\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
