"""The FEM's front: a case and its model in, a :class:`~chutefem.solution.Solution` out.

strategy.Strategy finds the discrete solution; this module measures it the way the method defines
(column integrals with the constraint's own quadrature, nodal fields) and hands over the ParaView
writer (fields.py), which needs the dolfinx mesh. A failed solve carries its last state as
``exc.last_state``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import dolfinx_solver  # noqa: F401  (before dolfinx)
from mpi4py import MPI

from ..errors import SolverError
from ..model.chute import ChuteModel
from ..schema import Case
from ..solution import Solution
from . import states
from .diagnostics import Columns, heights, profiles_from
from .fields import nodal_fields, write_field_file
from .newton import NewtonSolver
from .strategy import SolveReport, StartProvider, Strategy, target_is_adapted


def solve(case: Case, model: ChuteModel, comm=None, log: Callable = print, start: StartProvider | None = None,
          warm: list[dict] | None = None) -> Solution:
    """Solve ``case`` (its ``model``) on ``comm`` (default COMM_WORLD); ``start``: nxi -> a Solution to
    start a coupled case from (the marching solution, runs/dispatch.marching_start); ``warm``: the
    ``state``s of neighbouring cases' Solutions, tried first in turn."""
    t0, c0 = time.perf_counter(), time.process_time()
    nw, report = converged_solver(case, model, comm, log, start, warm=warm)
    try:
        return solution_of(case, nw, report, time.perf_counter() - t0, time.process_time() - c0)
    finally:
        nw.release()


def converged_solver(case: Case, model: ChuteModel, comm=None, log: Callable = print,
                     start: StartProvider | None = None, parameters: tuple[str, ...] = (),
                     warm: list[dict] | None = None) -> tuple[NewtonSolver, SolveReport]:
    """The converged solver of ``case`` (alive, for derivatives or further solves: call ``release``),
    ``parameters`` held as fields of its problem (fem/parameters.py)."""
    comm = comm if comm is not None else MPI.COMM_WORLD
    n = case.numerics
    log(f"chutefem fem: case '{case.name}' ({case.scene}), mesh {n.nx} x {n.nxi}, "
        f"degree {n.degree}, {comm.size} rank(s)")
    monitor = lambda it, r: log(f"    newton {it:2d}  |F| = {r:.3e}")
    strategy = Strategy(case, model, comm, log=log, monitor=monitor, start=start, parameters=parameters)
    try:
        return strategy.run(warm), strategy.report
    except SolverError as exc:
        if getattr(exc, "solver", None) is not None:
            exc.last_state = last_state(case, exc.solver, exc.report)
        raise


def mesh_stats(case: Case, nw: NewtonSolver) -> dict:
    n, disc = case.numerics, nw.problem.disc
    return {"nx": n.nx, "nxi": n.nxi, "degree": n.degree, "surface_grading": n.surface_grading,
            "inlet_grading": n.inlet_grading, "supg": n.supg, "species_scheme": disc.scheme,
            "xi_cells": "adapted to the inlet profile" if target_is_adapted(nw.problem.grid) else "graded"}


def solution_of(case: Case, nw: NewtonSolver, report: SolveReport, wall: float, cpu: float | None = None) -> Solution:
    """The converged solver's state as a Solution (collective: every rank gets every array); ``wall``
    and ``cpu``: the solve's wall-clock and processor time (s; this rank's)."""
    pb = nw.problem
    columns = Columns(pb)
    cols = columns.integrals(nw.x)
    columns.release()
    h = heights(pb, nw.x)
    profiles = profiles_from(pb, h, cols)
    x, xi, fields = nodal_fields(pb, nw.x)
    stats = {
        "mesh": mesh_stats(case, nw),
        "unknowns": pb.unknowns(), "newton_iterations": report.newton_iterations,
        "continuation_steps": report.continuation_steps,
        "stages": [{k: v for k, v in s.items() if k != "residuals"} for s in report.stages],
        "wall_time_s": wall, "cpu_time_s": cpu, "peak_memory_mb": peak_memory_mb(pb.comm), "mpi_ranks": pb.comm.size,
        # how grains leave a moving surface (docs/surface-closure.md): the box scheme's packed-top
        # trace, or the logit-Galerkin form's own surface node (non-conservative, no surface term)
        "surface_closure": case.surface_closure and ("trace" if pb.disc.box else "nodal"),
    }
    return Solution(method="fem", scene=case.scene, x=x, xi=xi, h=h, fields=fields, profiles=profiles,
                    stats=stats, case=case, model=pb.model,
                    write_fields=lambda folder: write_field_file(pb, h, folder), state=states.warm_state(pb, nw.x))


def last_state(case: Case, nw: NewtonSolver, report: SolveReport) -> Solution:
    """The last iterate of a failed solve (no profiles: its column integrals mean nothing)."""
    pb = nw.problem
    h = heights(pb, nw.x)
    x, xi, fields = nodal_fields(pb, nw.x)
    return Solution(method="fem", scene=case.scene, x=x, xi=xi, h=h, fields=fields, profiles=None,
                    stats={"stages": [dict(s) for s in report.stages]}, case=case, model=pb.model,
                    write_fields=lambda folder: write_field_file(pb, h, folder))


def peak_memory_mb(comm) -> float:
    """The peak resident memory of the processes of ``comm``, summed (MB)."""
    import resource

    return comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.SUM)
