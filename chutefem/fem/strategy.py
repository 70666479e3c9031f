"""Solution strategy: which starts, meshes and continuations a solve goes through, automatically.

A coupled case converges from a naive start only on coarse meshes; on fine meshes Newton needs a
good start. The stages, each a method of :class:`Strategy` (which holds what they share: the case,
its model and discretisation, the target grid, the starts, the report):

1. ``warm``: a sweep's neighbouring point (runs/batch.py): the converged state of a nearby case (a
   snapshot, any mesh) interpolated onto the finest mesh, plus the change of the inlet data
   (states.neighbour_guess), and Newton from it, capped at NEIGHBOUR_MAX_IT iterations and given up
   once NEIGHBOUR_STALL's iterations have not halved |F|; then the next neighbour's state.
2. ``direct`` (a coupled case with more than one mesh level): the finest mesh alone, from the
   marching solution at its nxi corrected by the FEM-marching difference measured on the same rows
   on fewer columns (``column_coarse``: the two discretisations differ across the layer, smoothly
   along x, while the marching solution resolves x finely), then from the plain marching solution.
3. ``sequencing``: the case on meshes coarsened 2^k times per direction (the coarsest <= ~8000 cells),
   each solution interpolated as the start of the next finer mesh; each level (``solve_level``) from
   the coarser level's state, else directly (flow, segregation) or from the marching start (coupled);
   if that fails, from the same start the continuation in the regularisation (``regularisation``:
   the shear-rate floor delta from DELTA_START down to the case's, for near-plug inlets), then the
   continuation in r (``continuation``: r = 1, a monodisperse flow with a passive tracer, to the
   target, each step from the tangent predictor), and last the marching solution at the case's nxi.

Every stage ends when its residual stops falling (stopping.py), not after a fixed count. The user
never tunes this; what was done is reported (stages, iterations). Newton converges to the same
discrete solution whichever path it takes (to its tolerance).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..model.chute import ChuteModel
from ..schema import Case
from ..solution import Solution
from . import inlet_grid, predictor, states
from .discretisation import Discretisation
from .mesh import Grid, NodeGrid, case_grid
from .newton import NewtonSolver, newton_options
from .problem import ChuteProblem

MAX_COARSE_CELLS = 8000
MIN_COARSE_NXI = 10
MIN_STEP_FRACTION = 1.0 / 256
FIRST_STEP_FRACTION = 1.0 / 2  # first r step, as a fraction of r_target - 1 (halved on failure)
DELTA_START = 1e-3  # shear-rate floor of the regularisation continuation's first stage
MIN_DELTA_STEP = 1.0 / 8  # its smallest step, in decades of delta
DIRECT_MAX_IT = 12  # Newton on the finest mesh from the marching start: else the sequencing
NEIGHBOUR_MAX_IT = 12  # Newton from a neighbouring case's state: else the cold path
NEIGHBOUR_STALL = (6, 0.5)  # ... and given up once 6 iterations have not halved |F|
COLUMN_COARSENING = 8  # a large case's finest mesh starts from its solution on 8x fewer columns ...
COLUMN_COARSE_MIN_CELLS = 50_000  # ... from this many cells (nx nxi), ...
MIN_COARSE_NX = 16  # ... keeping at least this many columns
INLET_COLUMNS = 16  # ... and the first this many columns, where the inlet region needs them
COLUMNS_MAX_IT = 8  # Newton from that start: else the marching start
COLUMNS_COARSE_RTOL = 1e-6  # the coarse columns' solve stops at this relative residual (its state is only a start)
ADAPTED = "cells in xi adapted to the inlet profile"  # NodeGrid.source of such a grid

StartProvider = Callable[[int], "Solution | None"]  # nxi -> a start on that many cells per column


@dataclass
class SolveReport:
    stages: list = field(default_factory=list)  # (kind, mesh, r, delta, iterations, converged, reason, residuals)

    @property
    def newton_iterations(self) -> int:
        return sum(s["iterations"] for s in self.stages)

    @property
    def continuation_steps(self) -> int:
        return sum(1 for s in self.stages if s["kind"] == "continuation" and s["converged"])


def sequencing_levels(target: Grid) -> list[Grid]:
    """The meshes of the sequencing, coarsest first, the target last."""
    k = 0
    while (target.coarsened(k).nx * target.coarsened(k).nxi > MAX_COARSE_CELLS
           and target.coarsened(k + 1).nxi >= MIN_COARSE_NXI):
        k += 1
    return [target.coarsened(j) for j in range(k, -1, -1)]


def coarse_columns(nx: int, stride: int, width: int) -> np.ndarray:
    """Indices of the columns kept out of 0..nx: ``width`` columns at stride 1 from the inlet, then
    ``width`` at stride 2, 4, ... until ``stride``, which continues to the outlet (always kept)."""
    keep, i, s = [0], 0, 1
    while i < nx:
        if s < stride and len(keep) > width * s.bit_length():
            s *= 2
        i = min(nx, i + s)
        keep.append(i)
    return np.asarray(keep)


def column_coarse_grid(target: Grid) -> Grid | None:
    """The target's rows (its xi nodes) on about COLUMN_COARSENING times fewer columns, its first
    INLET_COLUMNS columns all kept (coarsening by 2, 4, ... after them), for a target of at least
    COLUMN_COARSE_MIN_CELLS cells; else None."""
    if target.nx * target.nxi < COLUMN_COARSE_MIN_CELLS or target.nx // COLUMN_COARSENING < MIN_COARSE_NX:
        return None
    keep = coarse_columns(target.nx, COLUMN_COARSENING, INLET_COLUMNS)
    x = target.x_nodes()[keep]
    return NodeGrid(tuple(float(v) for v in x), tuple(float(v) for v in target.xi_nodes()),
                    getattr(target, "source", "node vectors"))


def target_grid(case: Case, model: ChuteModel, disc: Discretisation) -> Grid:
    """The finest grid of a case (grids.case_grid: numerics' cells or its mesh file), its xi nodes
    moved to where the inlet profile bends when ``numerics.resolve_inlet`` and the given cells miss
    the profiles' mass flux (inlet_grid.py): the same columns, another node vector in xi."""
    grid = case_grid(case)
    nodes = inlet_grid.adapted_xi_nodes(model, disc, grid.xi_nodes(), case.numerics.resolve_inlet)
    if nodes is None:
        return grid
    return NodeGrid(tuple(float(v) for v in grid.x_nodes()), tuple(float(v) for v in nodes), ADAPTED)


def target_is_adapted(grid: Grid) -> bool:
    return getattr(grid, "source", None) == ADAPTED


class StartCache:
    """The marching starts of one solve: ``provider(nxi)`` called on rank 0 once per nxi, turned into a
    snapshot of the FEM unknowns there (states.start_snapshot) and broadcast (None: no start)."""

    def __init__(self, provider: StartProvider | None, model: ChuteModel, disc: Discretisation, comm, log):
        self.provider, self.model, self.disc, self.comm, self.log = provider, model, disc, comm, log
        self.snapshots: dict[int, dict | None] = {}

    @property
    def found_any(self) -> bool:
        """A start existed: the marching solver found a steady state of the case."""
        return any(v is not None for v in self.snapshots.values())

    def guess(self, pb: ChuteProblem, nxi: int):
        """A new reduced vector on ``pb``: the marching solution with ``nxi`` cells per column, or None."""
        if nxi not in self.snapshots:
            snap = None
            if self.comm.rank == 0 and self.provider is not None:
                sol = self.provider(nxi)
                if sol is not None:
                    snap = states.start_snapshot(sol, self.disc, self.model.laws.rho, self.model.inlet.slip)
            self.snapshots[nxi] = self.comm.bcast(snap, root=0)
        snap = self.snapshots[nxi]
        if snap is None:
            return None
        self.log("  starting from the marching solution")
        return states.guess_from(pb, snap)


class Strategy:
    """The solve of one case: ``run`` returns the converged solver (its ``problem`` holds the mesh and
    forms) and the report. ``start``: nxi -> the marching Solution (from the layer above); ``parameters``:
    case keys the problem holds as fields (for sensitivities)."""

    def __init__(self, case: Case, model: ChuteModel, comm, log: Callable = print, monitor=None,
                 start: StartProvider | None = None, parameters: tuple[str, ...] = ()):
        self.case, self.model, self.comm, self.log, self.monitor = case, model, comm, log, monitor
        self.disc = Discretisation.of_case(case)
        self.parameters = tuple(parameters)
        self.target = target_grid(case, model, self.disc)
        self.starts = StartCache(start, model, self.disc, comm, log)
        self.report = SolveReport()

    # -- the building blocks ----------------------------------------------------------------
    def solver_on(self, grid: Grid, prefix: str, final_exact: bool = True) -> NewtonSolver:
        """A new problem on ``grid`` and its Newton solver."""
        pb = ChuteProblem(self.model, self.disc, grid, self.comm, self.parameters)
        return NewtonSolver(pb, newton_options(self.case), prefix=prefix, monitor=self.monitor,
                            final_exact=final_exact)

    def attempt(self, nw: NewtonSolver, x0, kind: str, max_it: int | None = None,
                stall: tuple[int, float] | None = None) -> bool:
        """Newton from ``x0``, recorded in the report as a stage of ``kind``; True if it converged."""
        pb = nw.problem
        its, reason = nw.solve(x0, max_it=max_it, stall=stall)
        ok = reason > 0
        self.report.stages.append({"kind": kind, "mesh": pb.grid.label, "r": pb.r, "delta": pb.delta,
                                   "iterations": int(its), "converged": ok, "reason": int(reason),
                                   "residuals": [float(v) for v in nw.history]})
        floor = f", delta = {pb.delta:.3g}" if kind == "regularisation" else ""
        self.log(f"  {kind:12s} mesh {pb.grid.label:>9s}  r = {pb.r:.4g}{floor}: "
                 f"{'converged' if ok else 'FAILED'} in {its} Newton iterations")
        return ok

    # -- the path ----------------------------------------------------------------------------
    def run(self, warm: list[dict] | None = None) -> NewtonSolver:
        """The converged solver of the case (a SolverError with the last state when no path converges)."""
        if target_is_adapted(self.target):
            self.log("  cells across the layer moved to where the inlet profile bends (numerics.resolve_inlet)")
        for state in warm or ():
            nw = self.from_neighbour(state)
            if nw is not None:
                return nw
        if self.direct_first():
            nw = self.direct()
            if nw is not None:
                return nw
        return self.sequencing()

    def direct_first(self) -> bool:
        """A coupled case with more than one mesh level is first tried on its finest mesh alone."""
        return (self.model.scene == "coupled" and self.model.laws.r > 1.0
                and len(sequencing_levels(self.target)) > 1)

    def from_neighbour(self, warm: dict) -> NewtonSolver | None:
        """The finest mesh's solver converged from the neighbour's state ``warm``, or None (released)."""
        nw = self.solver_on(self.target, "chute_warm_")
        try:
            ok = self.attempt(nw, states.neighbour_guess(nw.problem, warm), "neighbour", max_it=NEIGHBOUR_MAX_IT,
                              stall=NEIGHBOUR_STALL)
        except BaseException:
            nw.release()
            raise
        if ok:
            return nw
        self.log("  the neighbour's state is no start for this case")
        nw.release()
        return None

    def direct(self) -> NewtonSolver | None:
        """The finest mesh's solver converged from the corrected marching start, else from the plain one
        (capped at DIRECT_MAX_IT), or None (released: the sequencing follows)."""
        defect = self.column_coarse()
        nw = self.solver_on(self.target, "chute_direct_")
        try:
            guess = None if defect is None else self.corrected_start(nw.problem, defect)
            ok = guess is not None and self.attempt(nw, guess, "columns", max_it=COLUMNS_MAX_IT)
            if not ok:
                guess = self.starts.guess(nw.problem, self.target.nxi)
                ok = guess is not None and self.attempt(nw, guess, "marching", max_it=DIRECT_MAX_IT)
        except BaseException:
            nw.release()
            raise
        if ok:
            return nw
        self.log("  the marching start on the finest mesh did not converge: mesh sequencing")
        nw.release()
        return None

    def column_coarse(self) -> dict | None:
        """On ``column_coarse_grid`` (the target's rows, fewer columns): the FEM solution from the
        marching start minus that start, as a snapshot (the defect of the marching solution as a start),
        or None (no such grid, or no convergence there). Its solve stops at COLUMNS_COARSE_RTOL with
        plain inexact steps: its state is only a start."""
        grid = column_coarse_grid(self.target)
        if grid is None:
            return None
        nw = self.solver_on(grid, "chute_columns_", final_exact=False)
        pb = nw.problem
        try:
            guess = self.starts.guess(pb, self.target.nxi)
            if guess is None:
                return None
            marching = states.snapshot(pb, guess)
            nw.snes.setTolerances(rtol=COLUMNS_COARSE_RTOL)
            if not self.attempt(nw, guess, "marching", max_it=DIRECT_MAX_IT):
                return None
            fem = states.snapshot(pb, nw.x)
            out = {"x": fem["x"], "xi": fem["xi"], "comps": [a - b for a, b in zip(fem["comps"], marching["comps"])]}
            if "h" in fem:
                out["h"] = fem["h"] - marching["h"]
            return out
        finally:
            nw.release()

    def corrected_start(self, pb: ChuteProblem, defect: dict):
        """The marching start on ``pb`` plus ``defect`` (``column_coarse``), each interpolated onto the
        mesh (the defect lives on the FEM's nodes in xi, the marching snapshot on the marching solver's:
        one interpolation of their sum would mix the two), f kept in [0, 1]."""
        guess = self.starts.guess(pb, pb.grid.nxi)
        if guess is None:
            return None
        correction = states.guess_from(pb, defect)
        guess.axpy(1.0, correction)
        correction.destroy()
        states.clip_fraction(pb, guess)
        return guess

    def sequencing(self) -> NewtonSolver:
        """The mesh sequencing up to the target (a SolverError when a level fails)."""
        snap, nw = None, None
        try:
            for level, grid in enumerate(sequencing_levels(self.target)):
                if nw is not None:
                    nw.release()  # the coarser level's factors and matrices
                nw = self.solver_on(grid, f"chute{level}_")
                if not self.solve_level(nw, snap):
                    raise self.failure(nw)
                snap = states.snapshot(nw.problem, nw.x)
        except BaseException:
            if nw is not None:
                nw.release()  # its PETSc objects and options; its state stays readable
            raise
        return nw

    def solve_level(self, nw: NewtonSolver, snap: dict | None) -> bool:
        """One mesh level: from the coarser level's snapshot, else directly (flow, segregation) or from
        the marching start (coupled); if that fails, from the same start the continuation in the
        regularisation, then the continuation in r, then the marching solution at the case's nxi."""
        pb = nw.problem
        coupled = pb.model.scene == "coupled" and pb.coefficients.r_target > 1.0
        if snap is not None:
            start, kind = states.guess_from(pb, snap), "sequencing"
        elif not coupled:
            start, kind = states.naive_guess(pb), "direct"
        else:
            start, kind = self.starts.guess(pb, pb.grid.nxi), "marching"
        ok = start is not None and self.attempt(nw, start, kind)
        if not ok and start is not None:
            ok = self.regularisation(nw, start)
        if not ok and coupled:
            ok = self.continuation(nw)
        if not ok:
            guess = self.starts.guess(pb, self.case.numerics.nxi)  # the last resort
            if guess is not None:
                pb.set_r(pb.coefficients.r_target)
                ok = self.attempt(nw, guess, "marching start") or self.regularisation(nw, guess)
        return ok

    def continuation(self, nw: NewtonSolver, start=None) -> bool:
        """Continue r from 1 (from the state ``start`` at r = 1, else the naive guess) to its target,
        each step from the tangent predictor at the last converged state, grown after easy steps and
        halved after failures."""
        pb = nw.problem
        r_goal = pb.coefficients.r_target
        pb.set_r(1.0)
        if not self.attempt(nw, start if start is not None else states.naive_guess(pb), "continuation"):
            return False
        r_done, state = 1.0, nw.x.copy()
        slope = predictor.tangent(nw, state)
        step = FIRST_STEP_FRACTION * (r_goal - 1.0)
        while r_done < r_goal:
            r_next = min(r_goal, r_done + step)
            guess = state if slope is None else predictor.predicted_start(nw, state, slope, r_next - r_done)
            pb.set_r(r_next)
            if self.attempt(nw, guess, "continuation"):
                r_done, state = r_next, nw.x.copy()
                slope = predictor.tangent(nw, state)
                if self.report.stages[-1]["iterations"] <= 5:
                    step *= 1.5
            else:
                step *= 0.5
                if step < MIN_STEP_FRACTION * (r_goal - 1.0):
                    pb.set_r(r_done)
                    return False
        return True

    def regularisation(self, nw: NewtonSolver, start) -> bool:
        """From ``start``, the shear-rate floor delta continued from DELTA_START down to the case's own,
        a decade per step (halved, in log10, after a failure), each step from the last state. Where the
        inlet is nearly a plug the regularised stress switches sign over |gd| ~ delta, and Newton from a
        state with gd ~ 0 there moves by ~delta per iteration; at a larger delta it converges."""
        pb = nw.problem
        target = pb.coefficients.delta_target
        goal, first = math.log10(target), math.log10(DELTA_START)
        if goal >= first:
            return False
        pb.set_delta(DELTA_START)
        ok = self.attempt(nw, start, "regularisation")
        done, step, state = first, 1.0, nw.x.copy()
        while ok and done > goal:
            nxt = max(goal, done - step)
            pb.set_delta(target if nxt == goal else 10.0**nxt)
            if self.attempt(nw, state, "regularisation"):
                done, state = nxt, nw.x.copy()
            else:
                step *= 0.5
                ok = step >= MIN_DELTA_STEP
        if not ok:
            pb.set_delta(target)
        return ok

    # -- failure --------------------------------------------------------------------------------
    def failure(self, nw: NewtonSolver) -> SolverError:
        """The one-paragraph failure of the last stage, with the solver (its last state) attached."""
        last = self.report.stages[-1] if self.report.stages else {}
        hist = ", ".join(f"{r:.2e}" for r in last.get("residuals", [])[-6:])
        reason = last.get("reason", nw.snes.getConvergedReason())
        why = {-4: "the residual became NaN/Inf", -100: "the linear solver failed (singular LU: zero pivot)",
               -5: "SNES reason -5: maximum iterations", -6: "SNES reason -6: line search failed"}.get(
            reason, f"SNES reason {reason}")
        err = SolverError(
            f"Newton did not converge for case '{self.case.name}' at stage '{last.get('kind')}' on mesh "
            f"{last.get('mesh')} (r = {last.get('r', float('nan')):.4g}; {why}; last residuals: {hist}; "
            f"largest residual: {nw.largest_residual()}). "
            "Continuation and mesh sequencing were tried automatically. "
            + failure_advice(self.case.numerics.newton_max_it, last, reason, self.starts.found_any))
        err.solver = nw  # the last state, for inspection
        err.report = self.report
        return err


def failure_advice(newton_max_it: int, last: dict, reason: int, steady_found: bool) -> str:
    """What to change, from what the failure looked like; ``steady_found``: the marching solver
    converged on the case (its solution was a start), so a steady flowing state exists."""
    hist = last.get("residuals", [])
    if reason == -5 and len(hist) >= 3 and hist[-1] < 0.5 * hist[-2] and hist[-1] < 1e-2 * hist[0]:
        return (f"Newton was still converging (|F| {hist[0]:.1e} -> {hist[-1]:.1e}) when it reached "
                f"numerics.newton_max_it = {newton_max_it} iterations per stage: raise it.")
    if steady_found:
        return ("The marching solver did find a steady state for this case (it was the start of the last stage), "
                "so the case is physical and the FEM did not converge on it (strong segregation and inlets far "
                "from equilibrium are its known limits, docs/stiff-cases.md): run the case with "
                "--method marching, or try another FEM mesh (numerics.nx, numerics.nxi, "
                "numerics.surface_grading) or a larger numerics.newton_max_it.")
    return ("Check that the case has a steady flowing state (inclination well inside the flowing window, inlet "
            "not too far from equilibrium), or refine numerics.nxi / raise numerics.newton_max_it.")
