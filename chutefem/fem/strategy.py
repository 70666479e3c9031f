"""Solution strategy: mesh sequencing and continuation in the density ratio, automatic.

Measured in the feasibility study: the coupled r = 2 case converges from a
naive start only on coarse meshes; on 500 x 50 and finer Newton needs a good
start. So:

1. Mesh sequencing: the case is first solved on a mesh coarsened 2^k times
   per direction (k chosen so that the coarsest mesh has <= ~8000 cells), each
   solution interpolated as the start on the next finer mesh. On the finer
   levels Newton typically needs ~5 iterations. A coupled case with more than
   one level is first tried on its finest mesh alone from the marching solution
   at its nxi (``_direct``: 5 iterations at 1000 x 100 on the default case,
   against 5 + 6 + 6 over three levels); the sequencing only if that fails.
2. Coupled scene, coarsest level: Newton from the marching solution (computed
   in memory at the level's nxi) for as long as it converges (stopping.py: a stage
   ends when its residual stops falling, not after a fixed count); if that fails,
   continuation in r: r = 1 (which is a monodisperse flow with a passive tracer)
   to the target, the step grown after easy steps and halved after failures, each
   step started from the tangent predictor (predictor.py) at the last converged state.
   Before it, from the same start, the continuation in the shear-rate floor delta
   (``regularisation_continuation``: 1e-3 down to the case's, for near-plug inlets, where
   the regularised stress switches sign over |gd| ~ delta). If a fine level still fails,
   the same stages run on that level, and last the marching solution at the case's nxi.
3. A warm start (a sweep's neighbouring point, runs/batch.py): the converged state of
   a nearby case (a snapshot, any mesh) interpolated onto the finest mesh, plus the
   change of the inlet data (``neighbour_guess``), and Newton from it, capped at
   NEIGHBOUR_MAX_IT iterations; if that fails, the next neighbour's state, and after
   the last one all of the above from the beginning. Newton converges to the same
   discrete solution either way (to its tolerance), only the path differs. (A
   continuation from the neighbour's case to this one, stepping the parameters that
   differ with ChuteProblem.update, was measured on the paper's theta = 29 deg grid,
   before the causal box scheme, and cost more than this fallback: 39 Newton
   iterations for an f_T step where the cold path took 9.)

The user never tunes this; what was done is reported (stages, iterations).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..model.closures import from_top
from ..model.physics import expit, logit
from ..schema import Case
from ..solution import Solution
from . import forms, inlet_grid, predictor
from .mesh import Grid, NodeGrid, case_grid
from .problem import ChuteProblem

MAX_COARSE_CELLS = 8000
MIN_COARSE_NXI = 10
MIN_STEP_FRACTION = 1.0 / 256
FIRST_STEP_FRACTION = 1.0 / 2  # first r step, as a fraction of r_target - 1 (halved on failure)
DELTA_START = 1e-3  # shear-rate floor of the regularisation continuation's first stage
MIN_DELTA_STEP = 1.0 / 8  # its smallest step, in decades of delta
DIRECT_MAX_IT = 12  # Newton on the finest mesh from the marching start (5 on the default case): else sequencing
NEIGHBOUR_MAX_IT = 12  # Newton from a neighbouring case's state (3-11 where it works): else the cold path
NEIGHBOUR_STALL = (6, 0.5)  # ... and given up once 6 iterations have not halved |F| (see _warm)
COLUMN_COARSENING = 8  # a large case's finest mesh starts from its solution on 8x fewer columns ...
COLUMN_COARSE_MIN_CELLS = 50_000  # ... from this many cells (nx nxi), ...
MIN_COARSE_NX = 16  # ... keeping at least this many columns
INLET_COLUMNS = 16  # ... and the first this many columns, where the inlet region needs them
COLUMNS_MAX_IT = 8  # Newton from that start (3-4 where it works): else the marching start
COLUMNS_COARSE_RTOL = 1e-6  # the coarse columns' solve stops at this relative residual (its state is only a start)

StartProvider = Callable[[int], "Solution | None"]  # nxi -> a start on that many cells per column


@dataclass
class SolveReport:
    stages: list = field(default_factory=list)  # (mesh, r, iterations, converged)

    @property
    def newton_iterations(self) -> int:
        return sum(s["iterations"] for s in self.stages)

    @property
    def continuation_steps(self) -> int:
        return sum(1 for s in self.stages if s["kind"] == "continuation" and s["converged"])


def sequencing_levels(target: Grid) -> list[Grid]:
    k = 0
    while (target.coarsened(k).nx * target.coarsened(k).nxi > MAX_COARSE_CELLS
           and target.coarsened(k + 1).nxi >= MIN_COARSE_NXI):
        k += 1
    return [target.coarsened(j) for j in range(k, -1, -1)]


def _attempt(pb: ChuteProblem, xr0, kind: str, report: SolveReport, log, max_it: int | None = None,
             stall: tuple[int, float] | None = None) -> bool:
    its, reason = pb.solve(xr0, max_it=max_it, stall=stall)
    ok = reason > 0
    report.stages.append({"kind": kind, "mesh": pb.spec.label, "r": pb.r, "delta": pb.delta, "iterations": int(its),
                          "converged": ok, "reason": int(reason),
                          "residuals": [float(x) for x in pb.newton.history]})
    floor = f", delta = {pb.delta:.3g}" if kind == "regularisation" else ""
    log(f"  {kind:12s} mesh {pb.spec.label:>9s}  r = {pb.r:.4g}{floor}: "
        f"{'converged' if ok else 'FAILED'} in {its} Newton iterations")
    return ok


def continuation(pb: ChuteProblem, report: SolveReport, log, start=None) -> bool:
    """Continue r from 1 (or from the state ``start`` at r = 1) to its target."""
    r_goal = pb.r_target
    pb.set_r(1.0)
    if not _attempt(pb, start if start is not None else pb.naive_guess(), "continuation", report, log):
        return False
    r_done, state = 1.0, pb.newton.xr.copy()
    slope = predictor.tangent(pb, state)
    step = FIRST_STEP_FRACTION * (r_goal - 1.0)
    while r_done < r_goal:
        r_next = min(r_goal, r_done + step)
        guess = state if slope is None else predictor.predicted_start(pb, state, slope, r_next - r_done)
        pb.set_r(r_next)
        if _attempt(pb, guess, "continuation", report, log):
            r_done, state = r_next, pb.newton.xr.copy()
            slope = predictor.tangent(pb, state)
            if report.stages[-1]["iterations"] <= 5:
                step *= 1.5
        else:
            step *= 0.5
            if step < MIN_STEP_FRACTION * (r_goal - 1.0):
                pb.set_r(r_done)
                return False
    return True


def solve(case: Case, comm, log=print, monitor=None, start: StartProvider | None = None,
          parameters: tuple[str, ...] = (), warm: list[dict] | None = None) -> tuple[ChuteProblem, SolveReport]:
    """Solve ``case`` on ``comm``; ``start``: nxi -> a Solution (the marching solution, from the
    layer above) to start the coupled scene from, and the last resort of a failed level;
    ``parameters``: case keys the problem holds as fields (ChuteProblem), for sensitivities;
    ``warm``: states of nearby cases' solutions (solve.warm_state) to try first, in turn."""
    target = target_grid(case)
    if target_is_adapted(target):
        log("  cells across the layer moved to where the inlet profile bends (numerics.resolve_inlet)")
    report = SolveReport()
    for state in warm or ():
        pb = _warm(case, target, comm, state, report, log, monitor, parameters)
        if pb is not None:
            return pb, report
    starts, snap, pb = StartCache(start, comm, log), None, None
    if direct_first(case, target):
        pb = _direct(case, target, comm, starts, report, log, monitor, parameters)
        if pb is not None:
            return pb, report
    try:
        for level, spec in enumerate(sequencing_levels(target)):
            if pb is not None:
                pb.release()  # the coarser level's factors and matrices: ~15 % of the peak memory
            pb = ChuteProblem(case, spec, comm, prefix=f"chute{level}_", monitor=monitor, parameters=parameters)
            if not _solve_level(pb, snap, starts, report, log):
                # a marching solution existed: the case has a steady state, the FEM missed it
                raise newton_failure(case, pb, report, starts.found_any)
            snap = pb.snapshot()
    except BaseException:
        if pb is not None:
            pb.release()  # its PETSc solver and options; its state stays readable (SolverError.problem)
        raise
    return pb, report


def direct_first(case: Case, target: Grid) -> bool:
    """Whether the coupled case is first tried on its finest mesh alone, from the marching solution
    at the finest nxi (``_direct``), before the mesh sequencing: where there is more than one level."""
    return case.scene == "coupled" and case.laws().r > 1.0 and len(sequencing_levels(target)) > 1


def _direct(case: Case, target: Grid, comm, starts: StartCache, report: SolveReport, log, monitor,
            parameters) -> ChuteProblem | None:
    """The finest level's problem converged from the marching solution at its own nxi, or None
    (released: the mesh sequencing follows, and its last resort is this same start again).

    Why first: that start is within ~1e-4 of the FEM solution in h (the cross-check of a run
    solves it anyway and reuses it), so the coarse levels buy no iterations on the finest one;
    measured on the default case at 1000 x 100: 5 Newton iterations on the finest level from it
    against 6 from the 500 x 50 level, which itself took 6 after 5 on 250 x 25 (17 in all, 13
    factorisations). Capped at DIRECT_MAX_IT so that a start that converges slowly hands over
    to the sequencing early."""
    defect = _column_coarse(case, target, comm, starts, report, log, monitor)
    pb = ChuteProblem(case, target, comm, prefix="chute_direct_", monitor=monitor, parameters=parameters)
    try:
        guess = None if defect is None else _corrected_start(pb, starts, defect)
        ok = guess is not None and _attempt(pb, guess, "columns", report, log, max_it=COLUMNS_MAX_IT)
        if not ok:
            guess = starts.guess(pb, target.nxi)
            ok = guess is not None and _attempt(pb, guess, "marching", report, log, max_it=DIRECT_MAX_IT)
    except BaseException:
        pb.release()
        raise
    if ok:
        return pb
    log("  the marching start on the finest mesh did not converge: mesh sequencing")
    pb.release()
    return None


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


def _column_coarse(case: Case, target: Grid, comm, starts: StartCache, report: SolveReport, log,
                   monitor) -> dict | None:
    """On ``column_coarse_grid(target)`` (the same rows, fewer columns): the FEM solution from the
    marching start, minus that start, as a snapshot (the defect of the marching solution as a
    start), or None (no such grid, or no convergence there).

    Why: the two discretisations differ across the layer, a difference smooth along x, while the
    marching solution resolves x finely (its own steps); so the finest mesh starts from the marching
    solution plus the coarse columns' difference, interpolated along x (_corrected_start).
    Measured on the default case at 1000 x 100, 159 x 100 columns (column_coarse_grid) in 4
    iterations (0.9 s): 3 Newton iterations on the finest mesh at 25 and at 29 deg (|F_0| 8.9e-3 and
    1.5e-2), against 5 and 5 from the marching start (|F_0| 1.4 and 1.2). With uniform coarse columns
    (125 x 100) the start's residual sat at x < 10 (29 deg: |F_0| 0.42, 4 iterations). The coarse
    columns' solution itself as the start failed at 29 deg (|F_0| = 0.44, damped steps, 12 iterations
    without converging: they do not resolve the inlet region, the marching solution does).
    The coarse solve stops at COLUMNS_COARSE_RTOL with plain inexact steps (exact_last_step off):
    its state is only a start, and the finest mesh's |F_0| is the same to four digits as from a
    solve to 1e-10 (which took a step more, 0.5 s)."""
    grid = column_coarse_grid(target)
    if grid is None:
        return None
    pb = ChuteProblem(case, grid, comm, prefix="chute_columns_", monitor=monitor)
    try:
        guess = starts.guess(pb, target.nxi)
        if guess is None:
            return None
        marching = pb.snapshot(guess)
        pb.newton.snes.setTolerances(rtol=COLUMNS_COARSE_RTOL)
        pb.newton.exact_last_step = False
        if not _attempt(pb, guess, "marching", report, log, max_it=DIRECT_MAX_IT):
            return None
        fem = pb.snapshot()
        out = {"x": fem["x"], "xi": fem["xi"], "comps": [a - b for a, b in zip(fem["comps"], marching["comps"])]}
        if "h" in fem:
            out["h"] = fem["h"] - marching["h"]
        return out
    finally:
        pb.release()


def _corrected_start(pb: ChuteProblem, starts: StartCache, defect: dict):
    """The marching start on ``pb`` plus ``defect`` (_column_coarse), each interpolated onto the mesh,
    f kept in [0, 1].

    Why two interpolations: the defect lives on the FEM's nodes in xi, the marching snapshot on
    the marching solver's; adding the defect on the snapshot's grid first (one interpolation,
    0.15 s less at 1000 x 100) left |F_0| at 1.2 instead of 0.06 on the default case (the overburden
    rows below the free surface) and cost 3 more GMRES iterations."""
    guess = starts.guess(pb, pb.spec.nxi)
    if guess is None:
        return None
    correction = pb.guess_from(defect)
    guess.axpy(1.0, correction)
    correction.destroy()
    if "f" in pb.comps:  # f itself the unknown (the box scheme): a sum may leave [0, 1] by round-off
        red, c = pb.red, pb.comps.index("f")
        a = guess.getArray()[: red.nnon].reshape(-1, red.bs - red.nh)
        a[:, c] = np.clip(a[:, c], 0.0, 1.0)
        del a
    return guess


ADAPTED = "cells in xi adapted to the inlet profile"  # NodeGrid.source of such a grid


def target_grid(case: Case) -> Grid:
    """The finest grid of a case (grids.case_grid: numerics' cells or its mesh file), its xi nodes
    moved to where the inlet profile bends when ``numerics.resolve_inlet`` and the given cells miss
    the profiles' mass flux (inlet_grid.py): the same columns, another node vector in xi."""
    grid = case_grid(case)
    nodes = inlet_grid.adapted_xi_nodes(case, grid.xi_nodes())
    if nodes is None:
        return grid
    return NodeGrid(tuple(float(v) for v in grid.x_nodes()), tuple(float(v) for v in nodes), ADAPTED)


def target_is_adapted(grid: Grid) -> bool:
    return getattr(grid, "source", None) == ADAPTED


def _warm(case: Case, target: Grid, comm, warm: dict, report: SolveReport, log, monitor,
          parameters) -> ChuteProblem | None:
    """The finest level's problem converged from the snapshot ``warm``, or None (released).

    A start that has not halved |F| in NEIGHBOUR_STALL's 6 iterations is given up: measured on the
    flow scene's theta sweep (cases/paper/mono_theta_sweep.yaml, 1 deg apart), the neighbour's layer
    is wrong over most of the 10000 d chute and Newton crawls (24 -> 15.7 in 6, 10.2 in 12), so
    each point spent 2 x 12 iterations on its two neighbours before its cold path (14 on 250 x 13
    and 4 on 500 x 25); where a neighbour's start works (the theta = 29 deg r x f_T grid, 19 of
    19 points) |F_6| was at most 0.39 |F_0|, most converged in 3-5."""
    pb = ChuteProblem(case, target, comm, prefix="chute_warm_", monitor=monitor, parameters=parameters)
    try:
        ok = _attempt(pb, neighbour_guess(pb, warm), "neighbour", report, log, max_it=NEIGHBOUR_MAX_IT,
                      stall=NEIGHBOUR_STALL)
    except BaseException:
        pb.release()
        raise
    if ok:
        return pb
    log("  the neighbour's state is no start for this case")
    pb.release()
    return None


def neighbour_guess(pb: ChuteProblem, warm: dict):
    """The neighbour's solution plus what changed in the data: + naive guess here - naive guess there
    (the naive guess is the inlet data extended along x, so the difference carries a change of the
    inlet concentration, velocity or height, and of r in the overburden, to every column).

    Measured on the paper's 29 deg grid (250 x 25), r = 1.1, a step of the inlet concentration
    0.1 -> 0.3: with g = logit f the unknown, from the neighbour's solution alone Newton stalls at
    |F| = 3.3 (the inlet column's new Dirichlet data against the old interior), with the shift it
    converges in 7; with f the unknown (the causal box scheme) the shift in f starts at |F| = 13 and
    takes 13 iterations, the shift in logit f starts at 3.6 and takes 11."""
    xr = pb.guess_from(warm)
    if warm.get("naive") is None:
        return xr
    there, here = pb.guess_from(warm["naive"]), pb.naive_guess()
    if "f" in pb.comps:  # f itself the unknown: the shift in logit f, as with g (f stays in (0, 1))
        red, c = pb.red, pb.comps.index("f")
        cols = [v.getArray()[: red.nnon].reshape(-1, red.bs - red.nh)[:, c] for v in (xr, here, there)]
        f, f_here, f_there = (np.clip(v, forms.F_CLIP, 1.0 - forms.F_CLIP) for v in cols)
        shifted = expit(logit(f) + logit(f_here) - logit(f_there))
        cols[0][:] = shifted - f_here + f_there  # so that the generic shift below lands on it
    xr.axpy(1.0, here)
    xr.axpy(-1.0, there)
    here.destroy()
    there.destroy()
    return xr


def _solve_level(pb: ChuteProblem, snap: dict | None, starts: StartCache, report: SolveReport, log) -> bool:
    """One mesh level: from the coarser level's snapshot, else directly (flow, segregation) or
    from the marching start (coupled); if that fails, from the same start the continuation in
    the regularisation, then the continuation in r, then the marching solution at the case's
    nxi as the last resort (with the regularisation continuation if needed)."""
    coupled = pb.scene == "coupled" and pb.r_target > 1.0
    if snap is not None:
        start, kind = pb.guess_from(snap), "sequencing"
    elif not coupled:
        start, kind = pb.naive_guess(), "direct"
    else:
        # the marching solution on this level's column resolution (~0.5 s) is a start from
        # which the coarse level converges in ~5 Newton iterations; a bad start costs
        # little: its stage ends when the residual stops falling (stopping.stagnated)
        start, kind = starts.guess(pb, pb.spec.nxi), "marching"
    ok = start is not None and _attempt(pb, start, kind, report, log)
    if not ok and start is not None:
        ok = regularisation_continuation(pb, start, report, log)
    if not ok and coupled:
        ok = continuation(pb, report, log)
    if not ok:
        # last resort: the marching solution (a different, robust discretisation) as the start
        guess = starts.guess(pb, pb.case.numerics.nxi)
        if guess is not None:
            pb.set_r(pb.r_target)
            ok = (_attempt(pb, guess, "marching start", report, log)
                  or regularisation_continuation(pb, guess, report, log))
    return ok


def regularisation_continuation(pb: ChuteProblem, start, report: SolveReport, log) -> bool:
    """From ``start``, the shear-rate floor delta continued from DELTA_START down to the case's
    own, a decade per step (halved, in log10, after a failure), each step from the last state.

    Why: where the inlet is nearly a plug (a shear rate of ~0 above a thin sheared base layer)
    the regularised stress mu(I) P gd / sqrt(gd^2 + delta^2) switches sign over |gd| ~ delta,
    and Newton from a state with gd ~ 0 there moves by ~delta per iteration. Measured on the
    near-plug table (100 x 20 graded 10 in xi and x, r = 2): Newton from the marching start
    stagnated at delta = 1e-6 and converged in 6 iterations at delta = 1e-3; 1e-3 -> 1e-6 took
    8 + 16 + 22 + 28 iterations; the marching solver's own first step fails the same way
    (an implicit Euler step of 0.25 d from the plug converges at delta = 1e-4, not at 1e-6)."""
    goal, first = math.log10(pb.delta_target), math.log10(DELTA_START)
    if goal >= first:
        return False
    pb.set_delta(DELTA_START)
    ok = _attempt(pb, start, "regularisation", report, log)
    done, step, state = first, 1.0, pb.newton.xr.copy()
    while ok and done > goal:
        nxt = max(goal, done - step)
        pb.set_delta(pb.delta_target if nxt == goal else 10.0**nxt)
        if _attempt(pb, state, "regularisation", report, log):
            done, state = nxt, pb.newton.xr.copy()
        else:
            step *= 0.5
            ok = step >= MIN_DELTA_STEP
    if not ok:
        pb.set_delta(pb.delta_target)
    return ok


class StartCache:
    """The starts of one solve: ``provider(nxi)`` called on rank 0 once per nxi, turned into a
    snapshot of the problem's unknowns there and broadcast (None: no start)."""

    def __init__(self, provider: StartProvider | None, comm, log):
        self.provider, self.comm, self.log = provider, comm, log
        self.snapshots: dict[int, dict | None] = {}

    @property
    def found_any(self) -> bool:
        """A start existed: the marching solver found a steady state of the case."""
        return any(v is not None for v in self.snapshots.values())

    def guess(self, pb: ChuteProblem, nxi: int):
        if nxi not in self.snapshots:
            snap = None
            if self.comm.rank == 0 and self.provider is not None:
                sol = self.provider(nxi)
                snap = None if sol is None else start_snapshot(sol, pb.scene, pb.case, pb.species)
            self.snapshots[nxi] = self.comm.bcast(snap, root=0)
        snap = self.snapshots[nxi]
        if snap is None:
            return None
        self.log("  starting from the marching solution")
        return pb.guess_from(snap)


def start_snapshot(sol: Solution, scene: str, case: Case, species: str = "g") -> dict:
    """A Solution on cell-centre grids (the marching's) as a snapshot of the FEM unknowns
    (u, the species unknown ``species``: g = logit f or f, m the overburden), closed at xi = 0
    and 1 without extrapolating into P < 0: u = u_b at the base, m = 0 at the surface and the
    column's whole integral of rho at the base (a constant extension there left the m rows of
    the start a residual of rho dxi/2 per base cell, the largest of the start: 215 of |F| = 217
    at r = 5, 250 x 50), u linearly extrapolated to the surface and the species linearly in
    logit f to both ends (``_extrapolated``).

    Why the extrapolation: the depleted surface layer of f is exponential, so the node at
    xi = 1 is far below the top cell's centre value (measured on the default case, 1000 x 100:
    a constant closure put the surface nodes up to 0.25 in f and u 0.05 off the FEM solution,
    and Newton from it contracted only 2.5-5x per step for four steps: 6 iterations, 5
    factorisations; closed in logit: 5 and 4, on 500 x 50 7 -> 4, on 250 x 25 5 -> 4)."""
    xi, comps, kinds = sol.xi, [], []
    if "u" in sol.fields and scene != "segregation":
        comps.append(sol.fields["u"])
        kinds.append("u")
    if "f" in sol.fields:
        f = sol.fields["f"]
        comps.append(forms.species_values(f, species))
        kinds.append(species)
        if scene == "coupled":
            rho = case.laws().rho(f)
            # overburden int_xi^1 rho: cell-centre values, midpoint sums from the top
            dxi = np.diff(np.concatenate([[0.0], 0.5 * (xi[1:] + xi[:-1]), [1.0]]))
            column = from_top(rho * dxi)
            comps.append(column - 0.5 * rho * dxi)
            kinds.append("m")
            m_base = column[:, 0]
    closed = []
    for kind, c in zip(kinds, comps):
        if kind == "m":
            lo, hi = m_base, np.zeros(c.shape[0])
        elif kind == "u":
            lo, hi = np.full(c.shape[0], case.base.slip_velocity), _extrapolated(xi, c, -1, "u")
        else:
            lo, hi = _extrapolated(xi, c, 0, kind), _extrapolated(xi, c, -1, kind)
        closed.append(np.column_stack([lo, c, hi]))
    return {"x": sol.x, "xi": np.concatenate([[0.0], xi, [1.0]]), "comps": closed, "h": sol.h}


def _extrapolated(xi: np.ndarray, c: np.ndarray, end: int, kind: str) -> np.ndarray:
    """The cell-centre values ``c`` (columns x cells, centres ``xi``) extrapolated linearly from the
    two cells at ``end`` (0: the base, -1: the surface) to that boundary; f in logit f (it stays in
    (0, 1)), g and u as they are. One cell per column: the value itself."""
    if xi.size < 2:
        return c[:, end].copy()
    a, b = (0, 1) if end == 0 else (-1, -2)
    t = ((0.0 if end == 0 else 1.0) - xi[a]) / (xi[a] - xi[b])
    if kind == "f":
        g = forms.species_values(c[:, [a, b]], "g")
        return expit(g[:, 0] + t * (g[:, 0] - g[:, 1]))
    return c[:, a] + t * (c[:, a] - c[:, b])


def newton_failure(case: Case, pb: ChuteProblem, report: SolveReport, steady_found: bool = False) -> SolverError:
    """The one-paragraph failure. ``steady_found``: the marching solver converged on the case
    (its solution was a start), so a steady flowing state exists and the advice is about the FEM."""
    last = report.stages[-1] if report.stages else {}
    hist = ", ".join(f"{r:.2e}" for r in last.get("residuals", [])[-6:])
    reason = last.get("reason", pb.newton.snes.getConvergedReason())
    why = {-4: "the residual became NaN/Inf", -100: "the linear solver failed (singular LU: zero pivot)",
           -5: "SNES reason -5: maximum iterations", -6: "SNES reason -6: line search failed"}.get(
        reason, f"SNES reason {reason}")
    err = SolverError(
        f"Newton did not converge for case '{case.name}' at stage '{last.get('kind')}' on mesh "
        f"{last.get('mesh')} (r = {last.get('r', float('nan')):.4g}; {why}; last residuals: {hist}; "
        f"largest residual: {pb.largest_residual()}). "
        "Continuation and mesh sequencing were tried automatically. " + _advice(case, last, reason, steady_found)
    )
    err.problem = pb  # the last state, for inspection
    err.report = report
    return err


def _advice(case: Case, last: dict, reason: int, steady_found: bool) -> str:
    """What to change, from what the failure looked like."""
    hist = last.get("residuals", [])
    if reason == -5 and len(hist) >= 3 and hist[-1] < 0.5 * hist[-2] and hist[-1] < 1e-2 * hist[0]:
        return (f"Newton was still converging (|F| {hist[0]:.1e} -> {hist[-1]:.1e}) when it reached "
                f"numerics.newton_max_it = {case.numerics.newton_max_it} iterations per stage: raise it.")
    if steady_found:
        return ("The marching solver did find a steady state for this case (it was the start of the last stage), "
                "so the case is physical and the FEM did not converge on it (strong segregation and inlets far "
                "from equilibrium are its known limits, docs/stiff-cases.md): run the case with "
                "--method marching, or try another FEM mesh (numerics.nx, numerics.nxi, "
                "numerics.surface_grading) or a larger numerics.newton_max_it.")
    return ("Check that the case has a steady flowing state (inclination well inside the flowing window, inlet "
            "not too far from equilibrium), or refine numerics.nxi / raise numerics.newton_max_it.")
