"""``chutefem run --method fem``: solve, then write summary.json, profiles.csv, fields."""

from __future__ import annotations

import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (before dolfinx)
from mpi4py import MPI

from ..config import Case
from ..diagnostics import ColumnIntegrals, summarize
from ..errors import SolverError
from ..output import check_target, collective_run_dir, write_json
from . import strategy
from .fields import write_fields


def _keep_failed_state(exc: SolverError, target: Path, comm) -> None:
    """Write the last iterate to <target>.FAILED/ (never mistaken for a result)."""
    pb = getattr(exc, "problem", None)
    if pb is None:
        return
    failed = target.parent / f"{target.name}.FAILED"
    with collective_run_dir(failed, True, comm) as tmp:
        write_fields(pb, tmp)
        if comm.rank == 0:
            write_json(tmp / "summary.json", {"converged": False, "error": str(exc), "scene": pb.scene,
                                              "stages": [{k: v for k, v in s.items()} for s in exc.report.stages]})
    exc.failed_dir = failed


def run_fem(case: Case, target: Path, force: bool, log=print, comm=None) -> Path:
    comm = comm if comm is not None else MPI.COMM_WORLD
    t0 = time.perf_counter()
    check_target(target, force, comm)
    say = log if comm.rank == 0 else (lambda *a, **k: None)
    say(f"chutefem fem: case '{case.name}' ({case.scene}), mesh {case.numerics.nx} x {case.numerics.nxi}, "
        f"degree {case.numerics.degree}, {comm.size} rank(s)")
    try:
        pb, report = strategy.solve(case, comm, log=say, monitor=lambda it, r: say(f"    newton {it:2d}  |F| = {r:.3e}"))
    except SolverError as exc:
        _keep_failed_state(exc, Path(target), comm)
        raise
    cols = pb.column_integrals()
    ci = ColumnIntegrals(x=pb.red.xcol, h=pb.heights(), U=cols["U"], q=cols["q"], q_H=cols.get("q_H"),
                         F=cols.get("F"), X=cols.get("X"))
    results = summarize(case, ci, pb.f_range())
    for w in results["warnings"]:
        say(f"  warning: {w}")
    wall = time.perf_counter() - t0
    summary = {
        "case": case.model_dump(mode="json"), "scene": case.scene, "method": "fem",
        "mesh": {"nx": case.numerics.nx, "nxi": case.numerics.nxi, "degree": case.numerics.degree,
                 "surface_grading": case.numerics.surface_grading, "inlet_grading": case.numerics.inlet_grading,
                 "supg": case.numerics.supg, "species_scheme": case.species_scheme},
        "unknowns": pb.unknowns(), "newton_iterations": report.newton_iterations,
        "continuation_steps": report.continuation_steps,
        "stages": [{k: v for k, v in s.items() if k != "residuals"} for s in report.stages],
        "wall_time_s": wall, "peak_memory_mb": pb.peak_memory_mb(), "mpi_ranks": comm.size,
        "converged": True, **results,
    }
    with collective_run_dir(target, force, comm) as tmp:
        files = write_fields(pb, tmp)
        if comm.rank == 0:
            ci.write_csv(tmp / "profiles.csv")
            summary["fields"] = files
            summary["wall_time_s"] = time.perf_counter() - t0
            write_json(tmp / "summary.json", summary)
    say(f"  h_outlet = {results['h_outlet']:.6g}, v_avg_outlet = {results['v_avg_outlet']:.6g}, "
        f"flux_error = {results['flux_error']:.1e}, wall {summary['wall_time_s']:.1f} s")
    return Path(target)
