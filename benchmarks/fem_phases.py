"""Time per phase of one FEM solve (in-process; forms must be JIT-cached).

Wraps the strategy's building blocks with time.perf_counter and reports, per
mesh level: mesh generation, problem set-up (space, Reduction, forms),
Newton (split into residual and Jacobian assembly, the reduction T^T (J T), and the rest
= MUMPS analysis/factorisation/solve; with the number of LU factorisations),
snapshot/interpolation. Extra PETSc options may be passed with PETSC_OPTIONS.
Prints the phases and writes them as Markdown to docs/results/fem_phases_<nx>x<nxi>_<ranks>ranks.md
(``--table FILE`` writes elsewhere).

    python benchmarks/fem_phases.py [--nx 1000 --nxi 100]
    mpiexec -n 2 python benchmarks/fem_phases.py
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import dolfinx_solver  # noqa: F401  (before dolfinx)
from harness import ROOT, write_table
from mpi4py import MPI

from chutefem.case_model import build_model
from chutefem.fem import newton as fnewton
from chutefem.fem import problem as fproblem
from chutefem.fem import states as fstates
from chutefem.fem import strategy
from chutefem.loading import load_case
from chutefem.runs.dispatch import marching_start

# what the tables' figures depend on (the FEM phases' times): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem",
)

T = defaultdict(float)


def timed(mod, name, key):
    f = getattr(mod, name)

    def g(*a, **k):
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            T[key(a) if callable(key) else key] += time.perf_counter() - t0
    setattr(mod, name, g)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="cases/default.yaml")
    ap.add_argument("--nx", type=int, default=1000)
    ap.add_argument("--nxi", type=int, default=100)
    ap.add_argument("--table", type=Path, default=None)
    a = ap.parse_args()
    comm = MPI.COMM_WORLD
    case = load_case(a.case, overrides=[f"numerics.nx={a.nx}", f"numerics.nxi={a.nxi}",
                                                  "numerics.surface_grading=1", "numerics.inlet_grading=1"])
    timed(fproblem, "create_mesh", lambda args: f"{args[0].label} mesh")
    CP, NS = fproblem.ChuteProblem, fnewton.NewtonSolver
    orig_init, orig_solve = CP.__init__, NS.solve

    def init(self, model, disc, grid, *args, **kw):
        t0 = time.perf_counter()
        orig_init(self, model, disc, grid, *args, **kw)
        T[f"{grid.label} setup(incl. mesh)"] += time.perf_counter() - t0

    def solve(self, x0, **kw):
        st = self.stats
        a0, p0, f0 = st.assembly_s, st.reduction_s, st.factorisations
        t0, c0 = time.perf_counter(), time.process_time()
        r = orig_solve(self, x0, **kw)
        lab = self.problem.grid.label
        T[f"{lab} newton total"] += time.perf_counter() - t0
        T[f"{lab} newton total (cpu)"] += time.process_time() - c0
        T[f"{lab}   assembly (F+J)"] += st.assembly_s - a0
        T[f"{lab}   reduction T^T (J T)"] += st.reduction_s - p0
        T[f"{lab}   its"] += r[0]
        T[f"{lab}   LU factorisations"] += st.factorisations - f0
        return r
    CP.__init__, NS.solve = init, solve
    timed(fstates, "snapshot", "snapshot")
    timed(fstates, "guess_from", "guess_from")
    t0, c0 = time.perf_counter(), time.process_time()
    model = build_model(case)
    strategy.Strategy(case, model, comm, log=lambda *x: None, start=marching_start(case, model, lambda *x: None)).run()
    T["TOTAL strategy"] = time.perf_counter() - t0
    T["TOTAL strategy (cpu)"] = time.process_time() - c0
    if comm.rank == 0:
        rows = ["| phase | seconds (a count for its and factorisations) |", "|---|---|"]
        for k in sorted(T):
            print(f"{k:32s} {T[k]:8.3f}")
            rows.append(f"| {k.strip()} | {T[k]:.3f} |")
        table = a.table or ROOT / "docs" / "results" / f"fem_phases_{a.nx}x{a.nxi}_{comm.size}ranks.md"
        write_table(table, rows, sys.argv, ROOT, f"The case {a.case} at {a.nx} x {a.nxi} on {comm.size} rank(s).")
        print(f"wrote {table}")


if __name__ == "__main__":
    main()
