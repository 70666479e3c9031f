"""Newton (PETSc SNES) on a problem's reduced system  F_r(x) = 0,  J_r = T^T J T (columns.Reduction).

Exact Jacobian (the problem's ``jacobian_form``), backtracking line search, the steps limited by
limiter.StepLimiter, each stage ended by stopping.StageTest. PETSc options: the module defaults
PETSC_OPTIONS merged with the problem's overrides, set under a prefix of this solver's own (solvers
never share options) and removed from the global database after use: the SNES, KSP and PC options
once setFromOptions has read them, the MUMPS ones (read at every symbolic factorisation) when the
solver is released.

Linear solves: a MUMPS LU of J_r (PORD ordering), reused across steps by lagging.LagPolicy, J_r
applied by operator.ReducedJacobian in the mode the step's plan asks for. PETSc refactors only when
J_r's state changes; the symbolic analysis is done once per mesh (same nonzero pattern). Dirichlet
conditions are imposed in the reduced space: x carries their values, their residual rows are
x - x_D and their Jacobian rows identity (MatZeroRows keeping the pattern, so the product's
pattern is reused).

Large systems (LEAN_MIN_UNKNOWNS reduced unknowns or more) are *lean*: MUMPS factorises in single
precision with the AMF ordering, and the full J is freed once reduced, so that the memory is the
factors and J_r; every step then runs FGMRES behind the LU.

``linear_solve(b, transpose=False)`` solves with J_r (or J_r^T) at the converged state for the
tangent predictor and the sensitivities: GMRES preconditioned by the last factors, J_r factorised
afresh at the state when they are too far from it.

A solver no longer referenced is freed like any Python object (its SNES, matrices, mesh and their
MPI communicators; ``release`` frees them at once): PETSc keeps the callbacks it is handed in C,
where the garbage collector cannot see them, so the solver hands it only weak references to itself.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass

import dolfinx_solver  # noqa: F401
from petsc4py import PETSc

from . import stopping
from .assembly import FullJacobian
from .diagnostics import largest_residual
from .lagging import LAG_MAX_KSP_ITS, LagPolicy, StepPlan
from .limiter import StepLimiter
from .operator import Mode, ReducedJacobian
from .problem import ChuteProblem

KSP_RTOL = 1e-9         # relative (true) linear residual of a Newton step at most (and of the predictor's solves)
LEAN_MIN_UNKNOWNS = 100_000  # from this many reduced unknowns: single-precision LU, no full J beside it (lean)
LEAN_ORDERING = 2            # ... and MUMPS's AMF ordering (ICNTL(7))
SOLVE_MAX_IT = 40    # GMRES iterations of a linear_solve before J_r at the state is factorised afresh
REFRESH_ITS = 10     # a linear_solve that needed more iterations factorises J_r at the state for the next ones

LINEAR_SOLVER_FAILURE = -100  # our reason code: PETSc raised inside SNESSolve

LATE_OPTIONS = ("mat_mumps_", "pc_precision")  # read at factorisation time, not by setFromOptions
PETSC_OPTIONS = {
    "snes_type": "newtonls", "snes_linesearch_type": "bt",
    "snes_rtol": 1e-10, "snes_atol": 1e-9, "snes_stol": 0.0, "snes_max_it": 50,
    # a failed (lagged) linear solve refreshes the LU instead of aborting Newton
    "snes_max_linear_solve_fail": 1000,
    # preonly with a fresh LU, FGMRES with a lagged one (set_krylov)
    "ksp_type": "preonly", "ksp_rtol": KSP_RTOL, "ksp_atol": 0.0,
    "ksp_max_it": 2 * LAG_MAX_KSP_ITS, "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
    # PORD ordering: fewer factorisation flops and less fill than METIS on these matrices
    "mat_mumps_icntl_7": 4, "mat_mumps_icntl_14": 200,
}


@dataclass
class SolverStats:
    """What a solver did: residuals (and those for forward differences), Jacobian assemblies,
    reductions (each followed by a factorisation), linear_solve calls and their Krylov iterations,
    and the time in assembly, in the reductions and in the forms' compilation (s)."""

    residuals: int = 0
    difference_residuals: int = 0
    jacobians: int = 0
    factorisations: int = 0
    linear_solves: int = 0
    transposed_solves: int = 0
    krylov_iterations: int = 0
    assembly_s: float = 0.0
    reduction_s: float = 0.0
    solve_s: float = 0.0


def set_krylov(ksp, krylov: bool, kind: str = PETSc.KSP.Type.FGMRES) -> None:
    """Make ``ksp`` apply the LU once (preonly) or precondition the Krylov method ``kind`` with it
    (right-preconditioned, so that it measures the true residual). FGMRES keeps the preconditioned
    directions, so forming the step costs no further LU solve; GMRES has a transposed solve."""
    if not krylov:
        if ksp.getType() != PETSc.KSP.Type.PREONLY:
            ksp.setType(PETSc.KSP.Type.PREONLY)
        return
    if ksp.getType() != kind:
        ksp.setType(kind)
        ksp.setGMRESRestart(2 * LAG_MAX_KSP_ITS)
        ksp.setPCSide(PETSc.PC.Side.RIGHT)
        ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)


def _weak(method):
    """``method`` as a callback that does not keep its object alive (a bound method held by PETSc,
    in C, would: the solver and its communicators would outlive their last reference; MPI runs out
    of communicators after a few thousand)."""
    ref = weakref.WeakMethod(method)

    def call(*args):
        return ref()(*args)

    return call


def _remove_prefixed(prefix: str, keys: tuple[str, ...]) -> None:
    """Remove ``prefix + key`` from PETSc's options database for each key present."""
    opts = PETSc.Options()
    for k in keys:
        if opts.hasName(prefix + k):
            opts.delValue(prefix + k)


class NewtonSolver:
    """Newton on ``problem``: ``options`` override PETSC_OPTIONS under ``prefix``; ``monitor(it, |F|)``
    per iteration; ``final_exact``: a stage ends with an exact last step (lagging.LagPolicy)."""

    def __init__(self, problem: ChuteProblem, options: dict | None = None, prefix: str = "chute_",
                 monitor=None, final_exact: bool = True):
        self.problem, self.monitor = problem, monitor
        red, comm = problem.red, problem.comm
        self.stats = SolverStats()
        self.history: list[float] = []
        self.lean = red.nred_global >= LEAN_MIN_UNKNOWNS
        # a prefix of this solver's own: the late options (read at each factorisation) of a solver not
        # yet released must not be another's
        self.prefix, self.options = f"{prefix}{id(self):x}_", {**PETSC_OPTIONS, **(options or {})}
        if self.lean and "mat_mumps_icntl_7" not in (options or {}):
            self.options["mat_mumps_icntl_7"] = LEAN_ORDERING
        self.policy = LagPolicy(self._single_precision(options or {}), self.lean, float(self.options["ksp_rtol"]),
                                final_exact)
        self.limiter = StepLimiter.of(problem)
        self.test = stopping.StageTest(_weak(self._history), problem.field_dofs(), comm)
        self.jacobian = FullJacobian(problem.jacobian_form, comm, fast=self.lean)
        self.operator = ReducedJacobian(problem, _weak(self._full_matrix), self.stats)
        self.x, self.F = red.create_reduced_vector(), red.create_reduced_vector()
        self._prebuilt = False     # J_r and its LU were made at the solve's start point (its first step's)
        self._at_state = False     # the operator is J_r at the state x (after a linear_solve assembled it)
        self._lu_at_state = False  # ... and the LU is of that J_r
        self._op = None            # the Python Mat of the operator, made with J_r
        self.snes = self._create_snes(comm)
        self.snes.setMonitor(_weak(self._monitor))
        self._set_callbacks()
        # an unreleased solver's options leave the database with it (release removes them at once)
        weakref.finalize(self, _remove_prefixed, self.prefix, tuple(self.options))

    def _history(self) -> list[float]:
        return self.history

    def _full_matrix(self):
        return None if self.jacobian is None else self.jacobian.mat

    def _single_precision(self, user: dict) -> bool:
        """Whether MUMPS factorises J_r in single precision (``pc_precision``; default: single on a lean
        system, when the LU is MUMPS's). Single factors take ~60 % of the memory of double ones; the
        steps then run FGMRES behind them and converge as with a double LU."""
        o = self.options
        if o.get("pc_type") != "lu" or o.get("pc_factor_mat_solver_type") != "mumps":
            return False
        if "pc_precision" not in user and self.lean:
            o["pc_precision"] = "single"  # (double, PETSc's default, is left unset: its plain path)
        return o.get("pc_precision") == "single"

    def _create_snes(self, comm):
        opts = PETSc.Options()
        for k, v in self.options.items():
            opts[self.prefix + k] = v
        snes = PETSc.SNES().create(comm)
        snes.setOptionsPrefix(self.prefix)
        snes.setFromOptions()
        ksp = snes.getKSP()
        ksp.setFromOptions()
        ksp.getPC().setFromOptions()
        # KSPSetFromOptions reads no tolerances for preonly (it returns before them), so a lagged
        # step's FGMRES would run at PETSc's defaults: set them here
        o = self.options
        ksp.setTolerances(rtol=float(o["ksp_rtol"]), atol=float(o["ksp_atol"]), max_it=int(o["ksp_max_it"]))
        self._remove_options(keep_late=True)
        return snes

    def _remove_options(self, keep_late: bool = False) -> None:
        _remove_prefixed(self.prefix, tuple(k for k in self.options if not (keep_late and k.startswith(LATE_OPTIONS))))

    def _set_callbacks(self):
        """Residual, step limiter, stage test and (once J_r exists) Jacobian: set again after a reset."""
        self.snes.setFunction(_weak(self._residual), self.F)
        self.snes.setLineSearchPreCheck(_weak(self._precheck))
        self.snes.setConvergenceTest(self.test)
        if self._op is not None:
            self.snes.setJacobian(_weak(self._jacobian), self._op, self.problem.red.Jr)

    # -- SNES callbacks -----------------------------------------------------------------------
    def _monitor(self, snes, it, rnorm):
        self.history.append(rnorm)
        if self.monitor is not None and self.problem.comm.rank == 0:
            self.monitor(it, rnorm)

    def _residual(self, snes, x, F):
        t0 = time.perf_counter()
        self.problem.residual(x, F)
        self.stats.assembly_s += time.perf_counter() - t0
        self.stats.residuals += 1

    def _precheck(self, x, y):
        """The full Newton step y at x (SNES takes x - lambda y): its physical size for the stage test,
        then the limits."""
        self.test.record_step(x, y)
        self.limiter(x, y)

    def _jacobian(self, snes, x, Jop, P):
        ksp = snes.getKSP()
        failed = ksp.getConvergedReason() < 0 or ksp.getIterationNumber() > LAG_MAX_KSP_ITS
        rtol, atol = snes.getTolerances()[:2]
        plan = self.policy.plan(self.history, failed, self.stats.factorisations, atol, rtol, self._prebuilt)
        self._execute(ksp, plan, x, snes.getFunction()[0])

    def _execute(self, ksp, plan: StepPlan, x, F) -> None:
        if plan.to_double:
            self._use_double(ksp)
        set_krylov(ksp, plan.krylov)
        if plan.rtol is not None:
            ksp.setTolerances(rtol=plan.rtol)
        if self._prebuilt:  # J and J_r were just built at this x by solve()
            self._prebuilt = False
            self.operator.set_mode(Mode.REDUCED)
            return
        if plan.differences:
            self.operator.set_mode(Mode.DIFFERENCES, x, F)
            return
        self.assemble_jacobian(x)
        if plan.fresh:
            self.reduce()  # P's state changes -> PETSc refactors (numeric phase only)

    def _use_double(self, ksp) -> None:
        """Factorise in double precision from now on (the next factorisation, with a new analysis)."""
        opts = PETSc.Options()
        if opts.hasName(self.prefix + "pc_precision"):
            opts.delValue(self.prefix + "pc_precision")  # PETSc's default: double
        self.options.pop("pc_precision", None)
        pc = ksp.getPC()
        pc.reset()  # drops the single factors; SNES sets the operators again before the next solve
        pc.setFromOptions()

    # -- the Jacobian ---------------------------------------------------------------------------
    def assemble_jacobian(self, x) -> None:
        """Assemble the full Jacobian at the reduced state ``x`` (the fields are left at x); J_r is
        applied through it (operator mode ASSEMBLED) until it is reduced."""
        t0 = time.perf_counter()
        self.problem.expand(x)
        if self.jacobian is None:  # a lean solver freed it (reduce)
            self.jacobian = FullJacobian(self.problem.jacobian_form, self.problem.comm, fast=self.lean)
        self.jacobian.assemble()
        self.operator.set_mode(Mode.ASSEMBLED)
        self.stats.assembly_s += time.perf_counter() - t0
        self.stats.jacobians += 1

    def reduce(self) -> None:
        """J_r = T^T J T with identity Dirichlet rows (the preconditioning matrix, factorised at its next
        use); products by J_r from now on (operator mode REDUCED). A lean solver frees J here."""
        t0 = time.perf_counter()
        red, bc = self.problem.red, self.problem.bc_idx
        red.ptap(self.jacobian.mat, detached=self.lean).zeroRows((bc + red.rstart).astype(PETSc.IntType), diag=1.0)
        self.stats.reduction_s += time.perf_counter() - t0
        self.stats.factorisations += 1
        self.operator.set_mode(Mode.REDUCED)
        if self.lean:
            self.jacobian.destroy()
            self.jacobian = None

    # -- solving ----------------------------------------------------------------------------------
    def solve(self, x0, max_it: int | None = None, stall: tuple[int, float] | None = None) -> tuple[int, int]:
        """Newton from ``x0`` (a reduced vector; its Dirichlet values are set here) into ``self.x``:
        (iterations, SNES reason). ``max_it`` caps the iterations of this solve only (default:
        snes_max_it); ``stall`` = (k, q) ends it as diverged once |F_k| > q |F_0| (StageTest.stall)."""
        bc = self.problem.bc_idx
        x0.getArray()[bc] = self.problem.bc_val
        x0.copy(self.x)
        self._at_state = self._lu_at_state = False
        if self.problem.red.Jr is None:
            self.assemble_jacobian(self.x)
            self.reduce()  # creates J_r: the symbolic product, once per mesh
            self._op = self.operator.mat()
            self.snes.setJacobian(_weak(self._jacobian), self._op, self.problem.red.Jr)
            self._prebuilt = True  # SNES's first Jacobian is at this very x: reuse it
        self.history = []
        self.policy.start_stage()
        t0 = time.perf_counter()
        default_max_it = self.snes.getTolerances()[3]
        if max_it is not None:
            self.snes.setTolerances(max_it=min(max_it, default_max_it))
        self.test.stall = stall
        try:
            self.snes.solve(None, self.x)
            reason = self.snes.getConvergedReason()
        except PETSc.Error as exc:
            if exc.__cause__ is not None:  # a Python exception in a callback (Ctrl-C, a bug)
                raise exc.__cause__ from None
            # the linear solver broke down (e.g. MUMPS on a zero pivot): a failed stage. The aborted
            # solve leaves its vectors read-locked and its factors broken: the SNES starts afresh
            reason = LINEAR_SOLVER_FAILURE
            self._restart_snes()
        finally:
            self.snes.setTolerances(max_it=default_max_it)
            self.test.stall = None
            self.snes.getKSP().setTolerances(rtol=float(self.options["ksp_rtol"]))
        if reason < 0 and reason != LINEAR_SOLVER_FAILURE:
            # a failed stage can leave NaNs in J_r and in the factors: the next stage starts clean
            self._restart_snes()
        self.stats.solve_s += time.perf_counter() - t0
        self.problem.expand(self.x)
        self._at_state = self._lu_at_state = False
        return self.snes.getIterationNumber(), reason

    def _restart_snes(self):
        last, last_F = self.x.duplicate(), self.F.duplicate()
        self.x.copy(last)  # reading a read-locked vector is allowed
        self.F.copy(last_F)  # the failed stage's residual: largest_residual reports from it
        self.snes.reset()
        self.x, self.F = last, last_F
        self._set_callbacks()
        self._prebuilt = False

    def largest_residual(self) -> str:
        """Where the last residual is largest (diagnostics.largest_residual)."""
        return largest_residual(self.problem, self.F)

    def linear_solve(self, b, transpose: bool = False, rtol: float = KSP_RTOL):
        """A new vector x with J_r x = b (J_r^T x = b with ``transpose``), J_r at the solver's state
        ``self.x``, to the relative (true) residual ``rtol``: GMRES preconditioned by the last LU; when
        it does not converge in SOLVE_MAX_IT iterations J_r is factorised at the state and the solve
        repeated, and after one that needed more than REFRESH_ITS the next solves get that fresh LU."""
        if not self._at_state:
            self.assemble_jacobian(self.x)
            self._at_state = True
        ksp = self.snes.getKSP()
        saved = ksp.getTolerances()
        set_krylov(ksp, True, PETSc.KSP.Type.GMRES)
        ksp.setTolerances(rtol=rtol, atol=0.0, max_it=SOLVE_MAX_IT)
        x = b.duplicate()
        try:
            for attempt in range(2):
                x.set(0.0)
                (ksp.solveTranspose if transpose else ksp.solve)(b, x)
                its = ksp.getIterationNumber()
                self.stats.krylov_iterations += its
                if ksp.getConvergedReason() > 0:
                    if its > REFRESH_ITS and not self._lu_at_state:
                        self._factorise_at_state()
                    break
                if attempt == 0:  # the factors are too far from the state
                    self._factorise_at_state()
            else:
                raise RuntimeError(f"linear solve did not converge (KSP reason {ksp.getConvergedReason()})")
        finally:
            r, a, d, m = saved
            ksp.setTolerances(rtol=r, atol=a, divtol=d, max_it=m)
        if transpose:
            self.stats.transposed_solves += 1
        else:
            self.stats.linear_solves += 1
        return x

    def _factorise_at_state(self) -> None:
        """J_r reduced from J at the state (J assembled there by linear_solve), factorised at its next use."""
        if self.jacobian is None:  # lean: freed by the last reduction
            self.assemble_jacobian(self.x)
        self.reduce()
        self._lu_at_state = True

    def release(self) -> None:
        """Free the PETSc objects (MUMPS factors, J, J_r) now, not at garbage collection (an abandoned
        mesh level would otherwise stay resident during the next one), and remove this solver's options
        from PETSc's global database."""
        self.snes.destroy()
        if self.jacobian is not None:
            self.jacobian.destroy()
            self.jacobian = None
        self.operator.free()
        if self._op is not None:
            self._op.destroy()
        self.problem.release()
        self._remove_options()


def newton_options(case) -> dict:
    """A case's overrides of PETSC_OPTIONS: Newton's tolerance and cap, then the case's own
    numerics.petsc_options (which may not repeat those two: the schema refuses it)."""
    n = case.numerics
    return {"snes_rtol": n.newton_rtol, "snes_max_it": n.newton_max_it, **n.petsc_options}
