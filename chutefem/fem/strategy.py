"""Solution strategy: mesh sequencing and continuation in the density ratio, automatic.

Measured in the feasibility study: the coupled r = 2 case converges from a
naive start only on coarse meshes; on 500 x 50 and finer Newton needs a good
start. So:

1. Mesh sequencing: the case is first solved on a mesh coarsened 2^k times
   per direction (k chosen so that the coarsest mesh has <= ~8000 cells), each
   solution interpolated as the start on the next finer mesh. On the finer
   levels Newton typically needs ~5 iterations.
2. Coupled scene, coarsest level: Newton from the marching solution (computed
   in memory at the level's nxi); if that fails within MARCHING_START_MAX_IT
   iterations, continuation in r: r = 1 (which is
   a monodisperse flow with a passive tracer) to the target, the step grown
   after easy steps and halved after failures, from the last converged state.
   If a fine level still fails, the same continuation runs on that level.

The user never tunes this; what was done is reported (stages, iterations).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..config import Case
from ..errors import SolverError
from .mesh import MeshSpec
from .problem import ChuteProblem

MAX_COARSE_CELLS = 8000
MIN_COARSE_NXI = 10
MIN_STEP_FRACTION = 1.0 / 256
FIRST_STEP_FRACTION = 1.0 / 2  # first r step, as a fraction of r_target - 1 (halved on failure)
MARCHING_START_MAX_IT = 15  # Newton from the marching start on the coarsest level: else continuation


@dataclass
class SolveReport:
    stages: list = field(default_factory=list)  # (mesh, r, iterations, converged)

    @property
    def newton_iterations(self) -> int:
        return sum(s["iterations"] for s in self.stages)

    @property
    def continuation_steps(self) -> int:
        return sum(1 for s in self.stages if s["kind"] == "continuation" and s["converged"])


def sequencing_levels(target: MeshSpec) -> list[MeshSpec]:
    k = 0
    while (target.coarsened(k).nx * target.coarsened(k).nxi > MAX_COARSE_CELLS
           and target.coarsened(k + 1).nxi >= MIN_COARSE_NXI):
        k += 1
    return [target.coarsened(j) for j in range(k, -1, -1)]


def _attempt(pb: ChuteProblem, xr0, kind: str, report: SolveReport, log, max_it: int | None = None) -> bool:
    its, reason = pb.solve(xr0, max_it=max_it)
    ok = reason > 0
    report.stages.append({"kind": kind, "mesh": pb.spec.label, "r": pb.r, "iterations": int(its),
                          "converged": ok, "reason": int(reason),
                          "residuals": [float(x) for x in pb.newton.history]})
    log(f"  {kind:12s} mesh {pb.spec.label:>9s}  r = {pb.r:.4g}: "
        f"{'converged' if ok else 'FAILED'} in {its} Newton iterations")
    return ok


def continuation(pb: ChuteProblem, report: SolveReport, log, start=None) -> bool:
    """Continue r from 1 (or from the state ``start`` at r = 1) to its target."""
    r_goal = pb.r_target
    pb.set_r(1.0)
    if not _attempt(pb, start if start is not None else pb.naive_guess(), "continuation", report, log):
        return False
    r_done, state = 1.0, pb.newton.xr.copy()
    step = FIRST_STEP_FRACTION * (r_goal - 1.0)
    while r_done < r_goal:
        r_next = min(r_goal, r_done + step)
        pb.set_r(r_next)
        if _attempt(pb, state, "continuation", report, log):
            r_done, state = r_next, pb.newton.xr.copy()
            if report.stages[-1]["iterations"] <= 5:
                step *= 1.5
        else:
            step *= 0.5
            if step < MIN_STEP_FRACTION * (r_goal - 1.0):
                pb.set_r(r_done)
                return False
    return True


def solve(case: Case, comm, log=print, monitor=None) -> tuple[ChuteProblem, SolveReport]:
    n = case.numerics
    target = MeshSpec(case.chute.length, n.nx, n.nxi, n.surface_grading, n.inlet_grading)
    report = SolveReport()
    snap = None
    pb = None
    marching = {}  # nxi -> the marching solution as a snapshot (None: none exists), solved once
    for level, spec in enumerate(sequencing_levels(target)):
        if pb is not None:
            pb.release()  # the coarser level's factors and matrices: ~15 % of the peak memory
        pb = ChuteProblem(case, spec, comm, prefix=f"chute{level}_", monitor=monitor)
        ok = False
        coupled = pb.scene == "coupled" and pb.r_target > 1.0
        if snap is not None:
            ok = _attempt(pb, pb.guess_from(snap), "sequencing", report, log)
        elif not coupled:
            ok = _attempt(pb, pb.naive_guess(), "direct", report, log)
        else:
            # the marching solution on this level's column resolution (~0.5 s) is a start
            # from which the coarse level converges in ~7 Newton iterations, where the
            # continuation in r needs ~20; capped, so that a bad start costs little
            guess = marching_start(case, pb, log, nxi=spec.nxi, cache=marching)
            if guess is not None:
                ok = _attempt(pb, guess, "marching", report, log, max_it=MARCHING_START_MAX_IT)
        if not ok and coupled:
            ok = continuation(pb, report, log)
        if not ok:
            # last resort: the marching solution (a different, robust discretisation) as the start
            guess = marching_start(case, pb, log, cache=marching)
            if guess is not None:
                pb.set_r(pb.r_target)
                ok = _attempt(pb, guess, "marching start", report, log)
        if not ok:
            # a marching solution existed: the case has a steady state, the FEM missed it
            raise newton_failure(case, pb, report, any(v is not None for v in marching.values()))
        snap = pb.snapshot()
    return pb, report


def marching_start(case: Case, pb: ChuteProblem, log, nxi: int | None = None, cache: dict | None = None):
    """The marching solution of the case, as a snapshot-shaped initial guess for ``pb``.

    The marching method converged on every row of the stiff-case matrix (inlets far
    from equilibrium, r = 10, both ends of the flowing window) where Newton from the
    naive start did not; its fields are interpolated onto the FEM mesh. It is computed
    in memory on rank 0 (``nxi`` cells per column, default numerics.nxi) and broadcast;
    ``cache`` (nxi -> snapshot or None) keeps it for the other stages and levels.
    """
    nxi = nxi or case.numerics.nxi
    if cache is not None and nxi in cache:
        snap = cache[nxi]
    else:
        snap = _marching_snapshot(case, pb, log, nxi)
        if cache is not None:
            cache[nxi] = snap
    if snap is None:
        return None
    log("  starting from the marching solution")
    return pb.guess_from(snap)


def _marching_snapshot(case: Case, pb: ChuteProblem, log, nxi: int):
    """The marching solution on rank 0, closed at xi = 0 and 1, broadcast (None if it failed)."""
    import numpy as np

    from ..errors import ChutefemError
    from ..marching.run import station_arrays
    from .problem import _logit

    snap = None
    if pb.comm.rank == 0:
        try:
            data = station_arrays(case, n=nxi)
        except ChutefemError as exc:
            log(f"  marching start unavailable: {exc}")
            data = None
        if data is not None:
            xi, comps = data["xi"], []
            if "u" in data and pb.scene != "segregation":
                comps.append(data["u"])
            if "f" in data:
                f = data["f"]
                comps.append(_logit(f))
                if pb.scene == "coupled":
                    rho = 1.0 + (pb.r_target - 1.0) * f
                    # overburden int_xi^1 rho: cell-centre values, midpoint sums from the top
                    dxi = np.diff(np.concatenate([[0.0], 0.5 * (xi[1:] + xi[:-1]), [1.0]]))
                    m = np.cumsum((rho * dxi)[:, ::-1], axis=1)[:, ::-1] - 0.5 * rho * dxi
                    comps.append(m)
            # close the cell-centre grids at xi = 0 and 1 (no extrapolation into P < 0):
            # u = u_b at the base, m = 0 at the surface, the rest constant to the boundary
            kinds = (["u"] if pb.scene != "segregation" else []) + (["g"] if "f" in data else []) + \
                (["m"] if pb.scene == "coupled" else [])
            closed = []
            for kind, c in zip(kinds, comps):
                lo = np.full(c.shape[0], case.base.slip_velocity) if kind == "u" else c[:, 0]
                hi = np.zeros(c.shape[0]) if kind == "m" else c[:, -1]
                closed.append(np.column_stack([lo, c, hi]))
            snap = {"x": data["x"], "xi": np.concatenate([[0.0], xi, [1.0]]), "comps": closed, "h": data["h"]}
    return pb.comm.bcast(snap, root=0)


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
                "from equilibrium are its known limits, README 'Stiff and extreme cases'): run the case with "
                "--method marching, or try another FEM mesh (numerics.nx, numerics.nxi, "
                "numerics.surface_grading) or a larger numerics.newton_max_it.")
    return ("Check that the case has a steady flowing state (inclination well inside the flowing window, inlet "
            "not too far from equilibrium), or refine numerics.nxi / raise numerics.newton_max_it.")
