"""When a Newton step gets a fresh LU of J_r and when it reuses (lags) the last one, and how
accurately a lagged step is solved.

A factorisation (with the Jacobian's assembly and reduction before it) costs as much as a dozen
residuals on large meshes, so J_r and its LU are lagged where that is safe: after a Newton step
that cut |F| by 1/LAG_CONTRACTION (J moved by O(|F|) only) and while the Krylov solver converges
in a few iterations; every stage starts with a fresh LU. A fresh double-precision LU is applied
once (an exact Newton step); a lagged one, or a single-precision one, preconditions FGMRES on J_r
at the new iterate, solved to the Eisenstat-Walker forcing (an inexact Newton step: the linear
residual a fixed power of the last contraction, loose far from the solution, tight near it), and
to EW_FINAL on the step predicted to end the stage (``final_exact``), so that a stage ends
quadratically as with exact steps. A lagged step applies J_r by forward differences of the
residual (no Jacobian assembled), except the final one, which multiplies by the assembled J (its
round-off does not depend on the partition: 1 and 2 MPI ranks agree to ~1e-14), and except on a
lean system, which keeps no full J beside the factors.

A fresh single-precision LU behind which the Krylov solver fails (an ill-conditioned J_r, where
single-precision pivots lose too much) switches the factorisation to double precision for the
rest of the solve.
"""

from __future__ import annotations

from dataclasses import dataclass

LAG_CONTRACTION = 0.2   # lag the LU only after a Newton step that cut |F| by 5x
LAG_MAX_KSP_ITS = 12    # ... and while the Krylov solver needs at most this many iterations
EW_GAMMA, EW_ALPHA = 1.0, (1.0 + 5.0**0.5) / 2  # Eisenstat-Walker forcing (choice 2, PETSc's constants)
EW_MAX = 0.1            # a lagged step's relative linear residual at most this,
EW_FINAL = 1e-6         # ... and at most this on the step that is to end the stage:
EW_FINAL_MARGIN = 100.0  # ... where eta |F_k| is predicted below this times the stage's target
FRESH_SINGLE_RTOL = 1e-4  # behind a fresh single LU at a stage's first step: this relative residual


@dataclass(frozen=True)
class StepPlan:
    """How one Newton step's linear system is solved: ``fresh`` (assemble, reduce and factorise J_r
    at the iterate), ``krylov`` (FGMRES behind the LU, else the LU applied once), its relative
    tolerance ``rtol`` (None: the solver's ksp_rtol), ``differences`` (J_r by forward differences of
    F: no Jacobian assembled), ``to_double`` (factorise in double precision from now on)."""

    fresh: bool
    krylov: bool
    rtol: float | None
    differences: bool = False
    to_double: bool = False


class LagPolicy:
    """The decisions of one solver. ``single``: the factorisation is in single precision (never an
    exact step); ``lean``: no full J beside the factors (every lagged step by differences);
    ``final_exact``: a lagged step predicted to end the stage is solved to EW_FINAL with the
    assembled J (off for a state that is only a start, whose stage ends at the plain forcing);
    ``ksp_rtol``: the floor of every forcing."""

    def __init__(self, single: bool, lean: bool, ksp_rtol: float, final_exact: bool = True):
        self.single, self.lean, self.ksp_rtol, self.final_exact = single, lean, ksp_rtol, final_exact
        self.eta = None          # the last lagged step's forcing
        self.fresh_last = False  # the last step had a fresh LU

    def start_stage(self) -> None:
        self.eta = None

    def plan(self, history, ksp_failed: bool, factorisations: int, atol: float, rtol: float,
             prebuilt: bool = False) -> StepPlan:
        """The plan of the next step from the residual ``history`` of the stage, whether the last
        Krylov solve failed (diverged, or more than LAG_MAX_KSP_ITS iterations), the factorisations so
        far and the stage's tolerances; ``prebuilt``: J_r and its LU were just made at this iterate."""
        to_double = not prebuilt and self.single and self.fresh_last and ksp_failed and factorisations > 0
        if to_double:
            self.single = False
        fresh = prebuilt or self._refresh(history, ksp_failed, factorisations)
        self.fresh_last = fresh
        if fresh:
            first = len(history) < 2  # a stage's first step is far from its end: an inexact step suffices
            tol = max(FRESH_SINGLE_RTOL if first else 0.0, self.ksp_rtol) if self.single else None
            return StepPlan(fresh=True, krylov=self.single, rtol=tol, to_double=to_double)
        eta, final = self.forcing(history, atol, rtol)
        return StepPlan(fresh=False, krylov=True, rtol=eta, differences=self.lean or not final, to_double=to_double)

    @staticmethod
    def _refresh(history, ksp_failed: bool, factorisations: int) -> bool:
        """A new LU unless Newton converges quadratically and the Krylov solver stays cheap (global
        quantities only: every rank decides alike)."""
        h = history
        return factorisations == 0 or len(h) < 2 or h[-1] > LAG_CONTRACTION * h[-2] or ksp_failed

    def forcing(self, history, atol: float, rtol: float) -> tuple[float, bool]:
        """(eta, final): the relative linear residual a lagged step must reach, Eisenstat and Walker's
        choice 2, eta_k = gamma (|F_k| / |F_k-1|)^alpha, safeguarded by gamma eta_k-1^alpha when that
        is above 0.1 (their rule), at most EW_MAX; at most EW_FINAL on the step that is to end the
        stage (``final``: eta_k |F_k| below EW_FINAL_MARGIN times the stage's target, max(atol,
        rtol |F_0|): the prediction is rough); never below ksp_rtol."""
        h = history
        eta = EW_GAMMA * (h[-1] / h[-2]) ** EW_ALPHA
        if self.eta is not None and EW_GAMMA * self.eta**EW_ALPHA > 0.1:
            eta = max(eta, EW_GAMMA * self.eta**EW_ALPHA)
        eta = min(EW_MAX, eta)
        final = self.final_exact and eta * h[-1] <= EW_FINAL_MARGIN * max(atol, rtol * h[0])
        if final:
            eta = min(eta, EW_FINAL)
        self.eta = max(eta, self.ksp_rtol)
        return self.eta, final
