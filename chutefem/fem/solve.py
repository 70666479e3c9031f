"""The FEM solver's front: a case in, a :class:`~chutefem.solution.Solution` out.

strategy.py finds the discrete solution (mesh sequencing, continuation); this module
measures it the way the method defines (column integrals with the constraint's own
quadrature, nodal fields) and hands over the ParaView writer (fields.py), which needs
the dolfinx mesh. A failed solve carries its last state as ``exc.last_state``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import dolfinx_solver  # noqa: F401  (before dolfinx)
from mpi4py import MPI

from ..errors import SolverError
from ..schema import Case
from ..solution import Profiles, Solution
from . import strategy
from .fields import nodal_fields, write_paraview
from .problem import ChuteProblem


def solve(case: Case, comm=None, log: Callable = print, start: strategy.StartProvider | None = None,
          warm: list[dict] | None = None) -> Solution:
    """Solve ``case`` on ``comm`` (default COMM_WORLD); ``start``: nxi -> a Solution to start
    a coupled case from (the marching solution, see runs/dispatch.marching_start); ``warm``:
    the ``state``s of neighbouring cases' Solutions, tried first in turn (strategy.solve)."""
    t0 = time.perf_counter()
    pb, report = solve_problem(case, comm, log, start, warm=warm)
    sol = solution_of(pb, report, time.perf_counter() - t0)
    pb.release()
    return sol


def solve_problem(case: Case, comm=None, log: Callable = print, start: strategy.StartProvider | None = None,
                  parameters: tuple[str, ...] = (), warm: list[dict] | None = None
                  ) -> tuple[ChuteProblem, strategy.SolveReport]:
    """The converged problem of ``case`` (its solver alive, for derivatives or further solves:
    call ``release``), ``parameters`` held as fields (fem/parameters.py)."""
    comm = comm if comm is not None else MPI.COMM_WORLD
    n = case.numerics
    log(f"chutefem fem: case '{case.name}' ({case.scene}), mesh {n.nx} x {n.nxi}, "
        f"degree {n.degree}, {comm.size} rank(s)")
    monitor = lambda it, r: log(f"    newton {it:2d}  |F| = {r:.3e}")
    try:
        return strategy.solve(case, comm, log=log, monitor=monitor, start=start, parameters=parameters, warm=warm)
    except SolverError as exc:
        if getattr(exc, "problem", None) is not None:
            exc.last_state = last_state(exc.problem, exc.report)
        raise


def solution_of(pb: ChuteProblem, report: strategy.SolveReport, wall: float) -> Solution:
    """The converged problem as a Solution (collective: every rank gets every array)."""
    case, n = pb.case, pb.case.numerics
    cols = pb.column_integrals()
    h = pb.heights()
    profiles = Profiles.from_integrals(pb.red.xcol, h, cols["U"], cols["q"], cols.get("q_H"),
                                       cols.get("f_mean"), cols.get("xif_mean"))
    x, xi, fields = nodal_fields(pb)
    stats = {
        "mesh": {"nx": n.nx, "nxi": n.nxi, "degree": n.degree, "surface_grading": n.surface_grading,
                 "inlet_grading": n.inlet_grading, "supg": n.supg, "species_scheme": case.species_scheme,
                 "xi_cells": "adapted to the inlet profile" if strategy.target_is_adapted(pb.spec) else "graded"},
        "unknowns": pb.unknowns(), "newton_iterations": report.newton_iterations,
        "continuation_steps": report.continuation_steps,
        "stages": [{k: v for k, v in s.items() if k != "residuals"} for s in report.stages],
        "wall_time_s": wall, "peak_memory_mb": pb.peak_memory_mb(), "mpi_ranks": pb.comm.size,
        # how grains leave a moving surface (docs/surface-closure.md): the box scheme's packed-top
        # trace, or the logit-Galerkin form's own surface node (non-conservative, no surface term)
        "surface_closure": case.surface_closure and ("trace" if case.species_scheme == "box" else "nodal"),
    }
    return Solution(method="fem", scene=case.scene, x=x, xi=xi, h=h, fields=fields, profiles=profiles,
                    stats=stats, case=case, paraview=lambda folder: write_paraview(pb, h, folder),
                    state=warm_state(pb))


def warm_state(pb: ChuteProblem) -> dict:
    """The converged state as a start for a neighbouring case (strategy.solve's ``warm``): its
    snapshot and the snapshot of its naive guess (the inlet data extended along x)."""
    naive = pb.naive_guess()
    state = {**pb.snapshot(), "naive": pb.snapshot(naive)}
    naive.destroy()
    return state


def last_state(pb: ChuteProblem, report: strategy.SolveReport) -> Solution:
    """The last iterate of a failed solve (no profiles: its column integrals mean nothing)."""
    h = pb.heights()
    x, xi, fields = nodal_fields(pb)
    return Solution(method="fem", scene=pb.scene, x=x, xi=xi, h=h, fields=fields, profiles=None,
                    stats={"stages": [dict(s) for s in report.stages]}, case=pb.case,
                    paraview=lambda folder: write_paraview(pb, h, folder))
