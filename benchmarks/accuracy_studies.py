"""The convergence studies of docs/accuracy-and-cost.md, and their tables.

Runs ``chutefem study`` on the default case twice (each resumable: finished levels are
reused), and writes the Markdown table each prints to docs/results/study_<name>.md and its
work-precision plot to postprocess/figures/work_precision_<name>.png, which the page includes:

- ``graded``: cells graded 10 towards the surface and 10 towards the inlet, FEM from
  250 x 25 (box species scheme and logit Galerkin) and marching, 3 levels each (about 3 min);
- ``uniform``: the former defaults' uniform 250 x 25 cells, the default ladders from them (about 2 min).

    python benchmarks/accuracy_studies.py [--only graded,uniform] [--force]
"""

from __future__ import annotations

import argparse
import shutil
import sys

from harness import ROOT, chutefem

from chutefem.provenance import table_note

# what the tables' figures depend on (the studies' errors, Newton counts and run times): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs",
)

STUDIES = {
    "graded": ["--methods", "fem,fem-logit,marching", "--levels", "3", "--fem-coarse", "250x25",
               "--set", "numerics.nxi=25", "--set", "numerics.surface_grading=10",
               "--set", "numerics.inlet_grading=10"],
    "uniform": ["--methods", "fem,fem-logit,marching",
                "--set", "numerics.nx=250", "--set", "numerics.nxi=25",
                "--set", "numerics.surface_grading=1", "--set", "numerics.inlet_grading=1"],
}
EXPLAINED = ("Errors are max over x against the study's marching reference (relative for h and v_avg, absolute "
             "in d for y_com and Delta y_com; f at the stations 0.1 L .. L); observed orders in brackets; wall "
             "time and peak memory of each level's own process.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(STUDIES))
    ap.add_argument("--force", action="store_true", help="rerun every level")
    a = ap.parse_args()
    stamp = table_note(sys.argv, ROOT)  # the code measured: the tree as the studies start
    for name in a.only.split(","):
        out = ROOT / "runs" / "rho2_theta25" / f"study_{name}"
        args = ["study", "cases/default.yaml", *STUDIES[name], "--out", str(out)]
        args += ["--force"] if a.force else ["--reuse"]  # the levels already solved for this very case are kept
        print(" ".join(["chutefem", *args]), flush=True)
        res = chutefem(args)
        sys.stdout.write(res.stdout)
        table = [line for line in res.stdout.splitlines() if line.startswith("|")]
        command = ["chutefem study cases/default.yaml", *STUDIES[name]]
        target = ROOT / "docs" / "results" / f"study_{name}.md"
        target.write_text(f"{stamp} It ran `{' '.join(command)}`. {EXPLAINED}\n\n" + "\n".join(table) + "\n")
        # the page's work-precision figure plots these run times: it is rewritten with the table
        figure = ROOT / "postprocess" / "figures" / f"work_precision_{name}.png"  # docs/figures links here
        shutil.copyfile(out / "work_precision.png", figure)
        print(f"wrote {target} and {figure}")


if __name__ == "__main__":
    main()
