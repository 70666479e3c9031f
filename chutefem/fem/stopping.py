"""When a Newton stage has converged, and when it has stopped converging.

PETSc's default test (|F| < atol, or |F| <= rtol |F_0|) is kept as it is; two decisions are
added, each for a failure of the stiff cases that the default test cannot see:

- **stagnation**: a stage whose residual has not fallen by STALL_FACTOR over the last
  STALL_WINDOW iterations has stopped converging (SNES_DIVERGED_LOCAL_MIN), so that the
  strategy moves on to its next start. The window is long because slow is not stuck: a
  sequencing stage may crawl for several iterations before Newton's quadratic phase. A fixed
  iteration cap in its place would put the strategy's path at an edge (one iteration more on
  another machine, a far costlier path).
- **a converged step where the residual has a floor**: the logit g = ln f/(1-f) of f at a
  depleted free surface tends to -infinity in the discrete solution (f_N ~ e^(-Pe)), and Newton
  moves it by ~1 per iteration, so the residual falls only linearly or sits at a floor while
  the state no longer changes. The stage has converged when the full Newton step, measured in
  the physical fields (u and m, h relative to their largest value, f = expit(g) absolutely), is
  below STEP_TOL, the residual has fallen FLOOR_DROP below the stage's first one and falls
  slower than FLOOR_RATE per iteration (so Newton's quadratic phase keeps the default test).

The cases that set these constants are in docs/design-notes.md ("Step limits and stage tests").
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc
from scipy.special import expit

STALL_WINDOW = 8      # iterations over which the residual must fall ...
STALL_FACTOR = 0.95   # ... by at least this factor (5 %), else the stage has stagnated
STEP_TOL = 1e-7       # largest physical Newton step of a converged state (relative; f absolute)
FLOOR_DROP = 1e-4     # ... with the residual at most this fraction of the stage's first one
FLOOR_RATE = 0.1      # ... and falling slower than this per iteration (not Newton's quadratic phase)

R = PETSc.SNES.ConvergedReason


def stagnated(history, window: int = STALL_WINDOW, factor: float = STALL_FACTOR) -> bool:
    """The residual norms ``history`` (one per iteration) stopped falling: the last one is above
    ``factor`` times the one ``window`` iterations before."""
    return len(history) > window and history[-1] > factor * history[-1 - window]


def physical_step(x, y, fields: dict, scales: dict) -> float:
    """Largest change of the physical fields in the Newton step x -> x - y (local arrays), to first
    order: f = expit(g) absolutely (f (1 - f) |dg|), every other field relative to ``scales[name]``
    (its largest magnitude). ``fields``: name -> local indices of that field's unknowns.

    First order in f because that is the Newton correction's size in f: where f is saturated
    (1e-34 at a depleted surface node) the step in g is round-off amplified by the vanishing
    Jacobian column (|dg| of order 1e3) and moves nothing the equations see; its nonlinear
    effect, expit(g - dg) - expit(g), would read as 1."""
    worst = 0.0
    if not np.all(np.isfinite(y)):  # a step with inf/NaN (a singular factorisation) is no step to accept
        return np.inf
    for name, idx in fields.items():
        if idx.size == 0:
            continue
        xa, ya = x[idx], y[idx]
        if name == "g":
            f = expit(xa)
            change = f * (1.0 - f) * np.abs(ya)
        elif name[:1] == "f" and name[1:].isdigit() or name == "f":  # a species' f itself: absolutely
            change = np.abs(ya)
        else:
            change = np.abs(ya) / max(scales[name], 1e-300)
        worst = max(worst, float(np.max(change)))
    return worst


class StageTest:
    """SNES convergence test of one ReducedNewton: PETSc's default decisions (SNESConvergedDefault:
    NaN, atol, rtol relative to the stage's first residual, stol, divtol), then the floor test
    and stagnation. ``history``: the monitor's residual norms of the running stage; ``step``:
    the physical size of the last full Newton step, set by ``record_step`` in the precheck."""

    def __init__(self, history, fields: dict, comm):
        self.history, self.fields, self.comm = history, fields, comm  # history: () -> list
        self.f0 = None
        self.step = None
        # (k, q): from iteration k on, a residual above q times the first one ends the stage as
        # diverged; None: no such test (ReducedNewton.solve sets it per solve: a warm start's)
        self.stall: tuple[int, float] | None = None

    def record_step(self, x, y) -> None:
        """Called with the full Newton step y (before any limiter shortens it) at the iterate x
        (no fields named: no floor test)."""
        if not self.fields:
            return
        xa, ya = x.getArray(readonly=True), y.getArray(readonly=True)
        scales = {k: self.comm.allreduce(float(np.max(np.abs(xa[i]), initial=0.0)), op=MPI.MAX)
                  for k, i in self.fields.items()}
        self.step = self.comm.allreduce(physical_step(xa, ya, self.fields, scales), op=MPI.MAX)

    def __call__(self, snes, it: int, norms) -> int:
        xnorm, ynorm, fnorm = norms
        rtol, atol, stol = snes.getTolerances()[:3]
        if it == 0:
            self.f0, self.step = fnorm, None
        if not np.isfinite(fnorm):
            return R.DIVERGED_FUNCTION_NANORINF
        if fnorm < atol:
            return R.CONVERGED_FNORM_ABS
        if it == 0:
            return R.ITERATING
        if fnorm <= rtol * self.f0:
            return R.CONVERGED_FNORM_RELATIVE
        if ynorm < stol * xnorm:
            return R.CONVERGED_SNORM_RELATIVE
        divtol = snes.getDivergenceTolerance()
        if divtol > 0 and fnorm > divtol * self.f0:
            return R.DIVERGED_DTOL
        if self.stall is not None and it >= self.stall[0] and fnorm > self.stall[1] * self.f0:
            return R.DIVERGED_DTOL
        h = self.history()
        slow = len(h) >= 2 and h[-1] > FLOOR_RATE * h[-2]
        if slow and self.step is not None and self.step <= STEP_TOL and fnorm <= FLOOR_DROP * self.f0:
            return R.CONVERGED_SNORM_RELATIVE
        if stagnated(h):
            return R.DIVERGED_LOCAL_MIN
        return R.ITERATING
