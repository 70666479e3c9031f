"""What a Newton step may do to the unknowns: the logit floor and the fraction-to-the-boundary rule.

Both shorten the step y of x -> x - y (SNES's precheck, and the continuation's predicted start):

* the logit floor: no g = logit f below LOGIT_FLOOR (f = 3.7e-44). Where the free surface is
  depleted the discrete f tends to 0 (g to -inf); a step that took g below ~-700 made f and its
  Jacobian columns underflow, and MUMPS failed on the near-zero pivots. No state below the floor
  carries any heavy grains a result could see.
* fraction to the boundary: no bounded unknown (h, the overburden m below the surface, a nodal f
  above -1/(r - 1)) loses more than FRACTION_TO_BOUNDARY of its distance to its bound; without it a
  full step can make m < 0 below the surface, the residual is NaN at the first trial point and the
  line search gives up at once.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

FRACTION_TO_BOUNDARY = 0.9  # a Newton step may take at most 90 % of a bounded unknown's distance to its bound
LOGIT_FLOOR = -100.0


class StepLimiter:
    """The limits of one problem: ``positive`` (local reduced indices) above ``lower``, ``logit`` the
    local indices of g = logit f (empty: f is not a logit), on ``comm`` (the step scale is global)."""

    def __init__(self, positive, lower, logit, comm):
        self.positive = np.asarray(positive, dtype=np.int64)
        self.lower = np.asarray(lower, dtype=float)
        self.logit = np.asarray(logit, dtype=np.int64)
        self.comm = comm

    @classmethod
    def of(cls, problem) -> StepLimiter:
        positive, lower = problem.bounded_unknowns()
        return cls(positive, lower, problem.field_dofs().get("g", ()), problem.comm)

    def __call__(self, x, y) -> None:
        self.floor_logit(x, y)
        self.keep_positive(x, y)

    def floor_logit(self, x, y) -> None:
        """Shorten the step y of x -> x - y in g so that no g goes below LOGIT_FLOOR."""
        if self.logit.size:
            xa = x.getArray(readonly=True)[self.logit]
            ya = y.getArray()
            ya[self.logit] = np.minimum(ya[self.logit], xa - LOGIT_FLOOR)
            del ya

    def keep_positive(self, x, y) -> None:
        """Scale the step y so that no bounded unknown loses more than FRACTION_TO_BOUNDARY of its
        distance to its bound (the same factor on every rank)."""
        s = 1.0
        if self.positive.size:
            xa = x.getArray(readonly=True)[self.positive] - self.lower
            ya = y.getArray(readonly=True)[self.positive]
            shrink = (ya > 0) & (xa > 0)
            if shrink.any():
                s = min(1.0, FRACTION_TO_BOUNDARY * float(np.min(xa[shrink] / ya[shrink])))
        s = self.comm.allreduce(s, op=MPI.MIN)
        if s < 1.0:
            y.scale(s)
