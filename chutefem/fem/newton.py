"""Newton (PETSc SNES) on the reduced system  T^T R(T x) = 0,  J_r = T^T J T (columns.Reduction.ptap).

Exact Jacobian (ufl.derivative), backtracking line search. PETSc options: the
module defaults PETSC_OPTIONS merged with the problem's overrides, set under a
unique prefix (solvers never share options) and removed from the global database
after use (the FESTIM pattern, instead of silencing PETSc's check for unused
options): the SNES, KSP and PC options once setFromOptions has read them, the MUMPS
ones (read at every symbolic factorisation: the first, and after an SNES reset)
when the solver is released.

Linear solves: a MUMPS LU (PORD ordering) of J_r. A factorisation (with the
Jacobian's assembly and reduction before it) costs as much as ~14 residuals at
1000 x 100, so J_r and its LU are *lagged* where that is safe: after a Newton
step that cut |F| by 1/LAG_CONTRACTION (J moved by O(|F|) only) and while GMRES
converges in a few iterations; every stage starts with a fresh LU. A fresh LU
is applied once (preonly, an exact Newton step); a lagged one preconditions
right-preconditioned FGMRES (which measures the true linear residual) on the
reduced Jacobian at the new iterate, applied matrix-free by forward differences
of the reduced residual (no Jacobian is assembled in a lagged step, except the
one predicted to end the stage: _forcing), to the Eisenstat-Walker forcing (an
inexact Newton step: the linear residual a fixed power of the last
contraction, loose far from the solution, tight near it).
Measured on the default case at 1000 x 100 from the marching start: 5 Newton
iterations either way; 4 LU factorisations and 5 Jacobians with the exact
steps, 1 and 1 with these (25 residuals for the differences); h(L) the same
to 5e-13. PETSc refactors only when J_r's state changes; the symbolic
analysis (ordering) is done once per mesh level (same nonzero pattern). The
steps converge to the same solution at the same SNES tolerances. After Newton
the KSP is left at ksp_rtol with the assembled operator, for the tangent and
sensitivity solves (which assemble J at the state and precondition with the
last factors).

Dirichlet conditions are imposed in the reduced space: x0 carries the values,
the residual rows are replaced by x - x_D and the Jacobian rows by identity
(MatZeroRows with KEEP_NONZERO_PATTERN so the product's pattern can be reused).

Large systems (LEAN_MIN_UNKNOWNS) factorise in single precision and free the full J once
reduced (_single_precision).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import dolfinx_solver  # noqa: F401
import numpy as np
import ufl
import ufl.algorithms
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from . import stopping
from .assembly import FullJacobian
from .jit import compile_form

LAG_CONTRACTION = 0.2   # lag the LU only after a Newton step that cut |F| by 5x
LAG_MAX_KSP_ITS = 12    # ... and while GMRES needs at most this many iterations
KSP_RTOL = 1e-9         # relative (true) linear residual of a Newton step at most (and outside Newton)
EW_GAMMA, EW_ALPHA = 1.0, (1.0 + 5.0**0.5) / 2  # Eisenstat-Walker forcing (choice 2, PETSc's constants)
EW_MAX = 0.1            # ... of a lagged step's GMRES: at most this relative linear residual,
EW_FINAL = 1e-6         # ... and at most this on the step that is to end the stage:
EW_FINAL_MARGIN = 100.0  # ... where eta |F_k| is predicted below this times the stage's target
MF_STEP = 1e-8          # forward-difference step of J_r v: this much (times max(1, |x|_inf)) in the largest unknown
LEAN_MIN_UNKNOWNS = 100_000  # from this many reduced unknowns: single-precision LU, no full J beside it (lean)
LEAN_ORDERING = 2            # ... and MUMPS's AMF ordering (ICNTL(7)), see _single_precision
FRESH_SINGLE_RTOL = 1e-4     # GMRES behind a fresh single LU at a stage's first step: this relative residual


FRACTION_TO_BOUNDARY = 0.9  # a Newton step may take at most 90 % of a positive unknown
LOGIT_FLOOR = -100.0        # no Newton step takes g = logit f below this (f = 3.7e-44), see _precheck

LINEAR_SOLVER_FAILURE = -100  # our reason code: PETSc raised inside SNESSolve


LATE_OPTIONS = ("mat_mumps_", "pc_precision")  # read at factorisation time, not by setFromOptions
PETSC_OPTIONS = {
    "snes_type": "newtonls", "snes_linesearch_type": "bt",
    "snes_rtol": 1e-10, "snes_atol": 1e-9, "snes_stol": 0.0, "snes_max_it": 50,
    # a failed (lagged) linear solve refreshes the LU instead of aborting Newton
    "snes_max_linear_solve_fail": 1000,
    # preonly with a fresh LU, GMRES with a lagged one (see set_krylov)
    "ksp_type": "preonly", "ksp_rtol": KSP_RTOL, "ksp_atol": 0.0,
    "ksp_max_it": 2 * LAG_MAX_KSP_ITS, "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
    # PORD ordering: 45 % fewer factorisation flops, 15 % less fill than METIS here
    "mat_mumps_icntl_7": 4, "mat_mumps_icntl_14": 200,
}


@dataclass(frozen=True)
class Constraints:
    """What the iteration must respect: Dirichlet rows (local reduced indices, values), the
    unknowns whose residual needs them above a bound (``positive``, local reduced indices, each
    above ``lower``, default 0: h and the overburden m, as P = K phi h m is under a square
    root; a nodal f above -1/(r - 1), where the mixture density vanishes; see
    ReducedNewton._keep_positive), and the local reduced indices of each named field
    (``fields``: the stopping test's physical step and the logit floor on g)."""

    bc_idx: np.ndarray
    bc_val: np.ndarray
    positive: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    fields: dict = field(default_factory=dict)
    lower: np.ndarray | None = None


class ReducedNewton:
    def __init__(self, w, F_ufl, red, constraints: Constraints, prefix: str = "chute_",
                 options: dict | None = None, monitor=None):
        """Newton on ``F_ufl`` (a residual form in the Function ``w``) reduced by ``red``;
        ``options`` override PETSC_OPTIONS under ``prefix``; ``monitor(it, |F|)`` per iteration."""
        V = w.function_space
        self.w, self.red = w, red
        self.positive = np.asarray(constraints.positive, dtype=np.int64)
        self.lower = (np.zeros(self.positive.size) if constraints.lower is None
                      else np.asarray(constraints.lower, dtype=float))
        self.fields = {k: np.asarray(v, dtype=np.int64) for k, v in constraints.fields.items()}
        self.history = []
        self.test = stopping.StageTest(lambda: self.history, self.fields, red.comm)
        self._forms(F_ufl, V)
        self.b = fpetsc.create_vector(V)                 # 0.11: takes a FunctionSpace
        self.lean = red.nred_global >= LEAN_MIN_UNKNOWNS
        self.J = FullJacobian(self.Jf, V.mesh.comm, fast=self.lean)
        self._wf, self._yf = self.A.createVecs()   # full-space work vectors of the products T^T A T
        self.Fr = red.create_reduced_vector()
        self.xr = red.create_reduced_vector()
        self.bc_idx = np.asarray(constraints.bc_idx, dtype=PETSc.IntType)
        self.bc_val = np.asarray(constraints.bc_val, dtype=PETSc.ScalarType)
        self.bc_glob = (self.bc_idx + red.rstart).astype(PETSc.IntType)
        self.monitor = monitor
        self.t_asm = 0.0
        self.t_ptap = 0.0
        self.n_F = 0
        self.n_J = 0
        self.n_factor = 0
        self._prebuilt = False
        self._eta = None  # the last lagged step's forcing (_forcing)
        self._mf = False  # the operator differences F (a lagged step) instead of multiplying by J
        self._final = False  # the lagged step is predicted to end the stage (_forcing)
        # ... and is then solved to EW_FINAL with the assembled J (False: a stage whose state is only a
        # start, as the coarse columns' of fem/strategy.py, ends at the plain forcing)
        self.exact_last_step = True
        self.n_Fmf = 0    # residuals evaluated for those differences
        # a prefix of this solver's own: the late options (read at each factorisation, PETSc's
        # precision among them) of a solver not yet released must not be another's (same name)
        self.prefix, self.options = f"{prefix}{id(self):x}_", {**PETSC_OPTIONS, **(options or {})}
        if self.lean and "mat_mumps_icntl_7" not in (options or {}):
            self.options["mat_mumps_icntl_7"] = LEAN_ORDERING
        self.single = self._single_precision(options or {})
        self._fresh_last = False  # the last linear solve had a fresh LU
        self._jr_current = False  # J_r is the Jacobian at the state A was assembled at (products by J_r)
        self.snes = self._create_snes(V.mesh.comm)
        self.snes.setMonitor(self._monitor)
        self._set_callbacks()

    def _single_precision(self, user: dict) -> bool:
        """Whether MUMPS factorises J_r in single precision (``pc_precision``; default: single on a
        lean system, when the LU is MUMPS's).

        A lean system (LEAN_MIN_UNKNOWNS reduced unknowns or more) keeps its memory to the factors
        and J_r: the factors in single precision, and the full Jacobian A freed once reduced (every
        lagged step, the last one included, takes its products from differences of F; A is
        assembled again only where a fresh LU or a tangent needs it).
        Why: at 1000 x 100 (3.0e5 unknowns) double factors take 714 MB, single ones 427 MB, A 174 MB,
        and the peak of a run fell from 1.39 GB to 0.94 GB (measured, default case); each Newton step
        then runs FGMRES behind the LU, 2-3 iterations to ksp_rtol behind a fresh single one (on J_r
        itself), so the steps converge as with the double LU. Its ordering is AMF (LEAN_ORDERING):
        analysis and factorisation 1.55 s against 1.84 s with PORD, 81 M factor entries against 78 M,
        the run 0.5 s shorter (medians of 4, interleaved); small systems keep PORD. Behind a fresh
        single LU at a stage's first step GMRES stops at FRESH_SINGLE_RTOL (1 iteration instead of 3,
        the same |F_1|: that far from the solution the step's own error is Newton's, not GMRES's).
        Below that size the factors are small and a fresh double LU is an exact Newton step (preonly).
        A fresh single LU that leaves GMRES unconverged (an ill-conditioned J_r, where single-precision
        pivots lose too much) falls back to double for the rest of the solve (_refresh_wanted)."""
        o = self.options
        if o.get("pc_type") != "lu" or o.get("pc_factor_mat_solver_type") != "mumps":
            return False
        if "pc_precision" not in user and self.lean:
            o["pc_precision"] = "single"  # (double, PETSc's default, is left unset: its plain path)
        return o.get("pc_precision") == "single"

    def _forms(self, F_ufl, V) -> None:
        """The residual and Jacobian forms, compiled (one assembly pass each: fem/quadrature.py)."""
        dw = ufl.TrialFunction(V)
        t0 = time.perf_counter()
        self.F = compile_form(F_ufl)
        self.Jf = compile_form(ufl.algorithms.expand_derivatives(ufl.derivative(F_ufl, self.w, dw)))
        self.t_compile = time.perf_counter() - t0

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
        # KSPSetFromOptions reads no tolerances for preonly (it returns before them), so the
        # GMRES of a lagged step ran at PETSc's defaults (rtol 1e-5, max_it 10000): set them here
        o = self.options
        ksp.setTolerances(rtol=float(o["ksp_rtol"]), atol=float(o["ksp_atol"]), max_it=int(o["ksp_max_it"]))
        self._remove_options(keep_late=True)
        return snes

    def _remove_options(self, keep_late: bool = False) -> None:
        opts = PETSc.Options()
        for k in self.options:
            if keep_late and k.startswith(LATE_OPTIONS):
                continue
            if opts.hasName(self.prefix + k):
                opts.delValue(self.prefix + k)

    def _set_callbacks(self):
        """Residual, step limiter and (once J_r exists) Jacobian: set again after an SNES reset."""
        self.snes.setFunction(self._F, self.Fr)
        self.snes.setLineSearchPreCheck(self._precheck)
        self.snes.setConvergenceTest(self.test)
        if self.red.Jr is not None:
            self.snes.setJacobian(self._J, self._operator(), self.red.Jr)

    def _precheck(self, x, y):
        """The Newton step y at x (SNES takes x - lambda y): its physical size for the stopping test,
        then the logit floor, then the fraction-to-the-boundary rule.

        Logit floor: where the free surface is depleted the discrete f_N tends to 0 (g to -inf);
        a step that took g below ~-700 made f and its Jacobian columns underflow, and MUMPS
        failed on the near-zero pivots (INFOG(1) = -9, measured at r = 4.34 on 125 x 25). No
        state below LOGIT_FLOOR carries any heavy grains that a result could see."""
        self.test.record_step(x, y)
        self.floor_logit(x, y)
        self._keep_positive(x, y)

    def floor_logit(self, x, y):
        """Shorten the step y of x -> x - y in g so that no g goes below LOGIT_FLOOR."""
        g = self.fields.get("g")
        if g is not None and g.size:
            xa = x.getArray(readonly=True)[g]
            ya = y.getArray()
            ya[g] = np.minimum(ya[g], xa - LOGIT_FLOOR)
            del ya

    def _keep_positive(self, x, y):
        """Fraction-to-the-boundary rule: shorten the Newton step x - y so that no unknown of
        ``positive`` loses more than FRACTION_TO_BOUNDARY of its distance to its lower bound
        (0, or ``lower``). Without it a full step
        can make m < 0 below the surface (or h < 0), the residual is NaN at the first trial
        point and the line search gives up at once (measured: the r continuation of r = 5 on a
        graded 125 x 25 mesh failed in 0 iterations at every step size after r = 4)."""
        s = 1.0
        if self.positive.size:
            xa = x.getArray(readonly=True)[self.positive] - self.lower  # distance to the bound
            ya = y.getArray(readonly=True)[self.positive]
            shrink = (ya > 0) & (xa > 0)
            if shrink.any():
                s = min(1.0, FRACTION_TO_BOUNDARY * float(np.min(xa[shrink] / ya[shrink])))
        s = self.red.comm.allreduce(s, op=MPI.MIN)
        if s < 1.0:
            y.scale(s)

    def _monitor(self, snes, it, rnorm):
        self.history.append(rnorm)
        if self.monitor is not None and self.red.comm.rank == 0:
            self.monitor(it, rnorm)

    # -- callbacks --
    def set_state(self, x):
        """Expand the reduced vector ``x`` into the full field the forms read (before an assembly)."""
        self.red.expand(x, self.w.x.petsc_vec)

    def _F(self, snes, x, Fr):
        t0 = time.perf_counter()
        self._residual(x, Fr)
        self.t_asm += time.perf_counter() - t0
        self.n_F += 1

    def _residual(self, x, Fr):
        """Fr = the reduced residual at x, Dirichlet rows x - x_D (self.w left at x)."""
        self.set_state(x)
        with self.b.localForm() as bl:
            bl.set(0.0)
        fpetsc.assemble_vector(self.b, self.F)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.red.restrict(self.b, Fr)
        xa = x.getArray(readonly=True)
        fa = Fr.getArray()
        fa[self.bc_idx] = xa[self.bc_idx] - self.bc_val
        del fa

    def _J(self, snes, x, Jop, P):
        ksp = snes.getKSP()
        fresh = self._prebuilt or self._refresh_wanted(ksp)
        self._fresh_last = fresh
        # a single-precision LU is never an exact step: GMRES behind it, to ksp_rtol when fresh
        self.set_krylov(ksp, lagged=not fresh or self.single)
        if not fresh:
            ksp.setTolerances(rtol=self._forcing(snes))
        elif self.single:  # a stage's first step is far from its end: an inexact step (1 GMRES iteration)
            first = len(self.history) < 2
            ksp.setTolerances(rtol=max(FRESH_SINGLE_RTOL if first else 0.0, float(self.options["ksp_rtol"])))
        if self._prebuilt:        # J and J_r were just built at this x by solve()
            self._prebuilt = False
            self._mf = False
            return
        # GMRES on J_r v by differences of F at x, no J assembled; but not on the stage's last step
        # (unless lean: no full J beside the factors)
        self._mf = not fresh and (self.lean or not self._final)
        if self._mf:
            x.copy(self._mf_x)
            snes.getFunction()[0].copy(self._mf_F)  # F at x: the right-hand side of this step
            return
        self.assemble_jacobian(x)
        if fresh:
            self._reduce()        # P's state changes -> PETSc refactors (numeric phase only)

    def assemble_jacobian(self, x):
        """Assemble the full Jacobian ``A`` at the reduced state ``x`` (which the fields are left at)."""
        t0 = time.perf_counter()
        self.set_state(x)
        if self.J is None:  # a lean system freed it (_reduce)
            self.J = FullJacobian(self.Jf, self.red.comm, fast=self.lean)
        self._jr_current = False  # products by this A until it is reduced
        self.J.assemble()
        self.t_asm += time.perf_counter() - t0
        self.n_J += 1

    @property
    def A(self):
        """The full-space Jacobian's PETSc matrix (None while a lean system has freed it)."""
        return None if self.J is None else self.J.mat

    def _reduce(self):
        """J_r = T^T J T with identity Dirichlet rows (the preconditioning matrix)."""
        t0 = time.perf_counter()
        self.red.ptap(self.A, detached=self.lean).zeroRows(self.bc_glob, diag=1.0)
        self.t_ptap += time.perf_counter() - t0
        self.n_factor += 1
        self._jr_current = True
        if self.lean:
            self.J.destroy()
            self.J = None

    def _refresh_wanted(self, ksp) -> bool:
        """A new LU unless Newton converges quadratically and GMRES stays cheap.

        Only global quantities (|F| history, KSP counts) decide: all ranks agree. A fresh
        single-precision LU behind which GMRES failed or needed more than LAG_MAX_KSP_ITS
        iterations switches the factorisation to double precision (_use_double)."""
        h = self.history
        failed = ksp.getConvergedReason() < 0 or ksp.getIterationNumber() > LAG_MAX_KSP_ITS
        if self.single and self._fresh_last and failed and self.n_factor > 0:
            self._use_double(ksp)
        return self.n_factor == 0 or len(h) < 2 or h[-1] > LAG_CONTRACTION * h[-2] or failed

    def _use_double(self, ksp) -> None:
        """Factorise in double precision from now on (the next factorisation, with a new analysis)."""
        opts = PETSc.Options()
        if opts.hasName(self.prefix + "pc_precision"):
            opts.delValue(self.prefix + "pc_precision")  # PETSc's default: double
        self.options.pop("pc_precision", None)
        pc = ksp.getPC()
        pc.reset()  # drops the single factors; SNES sets the operators again before the next solve
        pc.setFromOptions()
        self.single = False

    def _forcing(self, snes) -> float:
        """The relative linear residual a lagged step's GMRES must reach: Eisenstat and Walker's
        choice 2, eta_k = gamma (|F_k| / |F_k-1|)^alpha, safeguarded by gamma eta_k-1^alpha when that
        is above 0.1 (their rule), at most EW_MAX; and at most EW_FINAL on the step that is to end
        the stage (eta_k |F_k| below EW_FINAL_MARGIN times the stage's target: snes atol, rtol |F_0|;
        the margin because the prediction is rough: measured, 2.3e-9 predicted, 8.6e-10 reached,
        the target 1e-9); never below ksp_rtol.

        Why: a lagged LU solved to KSP_RTOL took 16 GMRES iterations on one step (0.12 s each at
        1000 x 100); to eta 2-3, with the same Newton iterations (measured, default case). Why
        EW_FINAL: an exact last step ends a stage quadratically, far below its tolerance, and the
        results matched that far (1 and 2 MPI ranks to 1e-12 in Delta y_com, tests/test_fem_mpi.py);
        a last step at the plain forcing (9e-6 there) ended at |F| = 4.9e-11 and 1.2e-12 apart.
        That last step multiplies by the assembled J (``_final``, see _J): the forward differences'
        round-off, which differs between rank counts, left them 1.2e-12 apart still (|F| 1.7e-11),
        the assembled J 5e-15 (|F| 1.2e-12)."""
        h = self.history
        eta = EW_GAMMA * (h[-1] / h[-2]) ** EW_ALPHA
        if self._eta is not None and EW_GAMMA * self._eta**EW_ALPHA > 0.1:
            eta = max(eta, EW_GAMMA * self._eta**EW_ALPHA)
        eta = min(EW_MAX, eta)
        rtol, atol = snes.getTolerances()[:2]
        self._final = self.exact_last_step and eta * h[-1] <= EW_FINAL_MARGIN * max(atol, rtol * h[0])
        if self._final:
            eta = min(eta, EW_FINAL)
        self._eta = max(eta, float(self.options["ksp_rtol"]))
        return self._eta

    @staticmethod
    def set_krylov(ksp, lagged: bool, krylov: str = PETSc.KSP.Type.FGMRES):
        """Make ``ksp`` apply a fresh LU (preonly) or a lagged one (right-preconditioned ``krylov``).

        preonly applies a fresh LU once. Newton's steps take FGMRES: it keeps the preconditioned
        directions Z = M^-1 V, so that x = Z y costs no further LU solve, where GMRES's x = M^-1 V y
        costs one per step (measured at 1000 x 100: the same iterations, the finest mesh's three
        steps 0.3 s shorter). The transposed solves of fem/sensitivity.py take GMRES (FGMRES has none)."""
        if not lagged:
            if ksp.getType() != PETSc.KSP.Type.PREONLY:
                ksp.setType(PETSc.KSP.Type.PREONLY)
            return
        if ksp.getType() != krylov:
            ksp.setType(krylov)
            ksp.setGMRESRestart(2 * LAG_MAX_KSP_ITS)
            ksp.setPCSide(PETSc.PC.Side.RIGHT)  # the true residual is what it measures
            ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)

    # -- the matrix-free reduced Jacobian (context of a petsc4py Python Mat) --
    def mult(self, mat, x, y):
        """y = T^T J T x; Dirichlet rows y = x, as the rows of J_r. In a lagged Newton step (self._mf)
        by a forward difference of F instead (_mf_mult), so that the step assembles no Jacobian."""
        if self._mf:
            self._mf_mult(x, y)
            return
        if self._jr_current:  # J_r was reduced from A at this state: one product instead of three
            self.red.Jr.mult(x, y)
            return
        self.red.T.mult(x, self._wf)
        self.A.mult(self._wf, self._yf)
        self.red.T.multTranspose(self._yf, y)
        ya = y.getArray()
        ya[self.bc_idx] = x.getArray(readonly=True)[self.bc_idx]
        del ya

    def _mf_mult(self, v, y):
        """y = (F_r(x + eps v) - F_r(x)) / eps at the step's base point x (_mf_x, F_r(x) in _mf_F);
        Dirichlet rows y = v, and the perturbation leaves the Dirichlet unknowns alone (m = 0 at the
        surface would go negative under sqrt(P) and ln m).

        Why: a lagged step needs J_r only in products, a few per step (Eisenstat-Walker forcing),
        and one residual costs 0.15 s at 1000 x 100 where the Jacobian (its five assembly passes)
        costs 1.4 s. The step eps moves the largest unknown by MF_STEP max(1, |x|_inf): a relative
        error of ~1e-7 in J_r v, far below the forcing the steps ask for (1e-1 .. 1e-4)."""
        t0 = time.perf_counter()
        vmax = v.norm(PETSc.NormType.INFINITY)
        if vmax == 0.0:
            y.set(0.0)
            return
        eps = MF_STEP * max(1.0, self._mf_x.norm(PETSc.NormType.INFINITY)) / vmax
        xp = self._mf_xp
        self._mf_x.copy(xp)
        xp.axpy(eps, v)
        xa = xp.getArray()
        xa[self.bc_idx] = self._mf_x.getArray(readonly=True)[self.bc_idx]
        del xa
        self._residual(xp, y)
        y.axpy(-1.0, self._mf_F)
        y.scale(1.0 / eps)
        ya = y.getArray()
        ya[self.bc_idx] = v.getArray(readonly=True)[self.bc_idx]
        del ya
        self.t_asm += time.perf_counter() - t0
        self.n_Fmf += 1

    def multTranspose(self, mat, x, y):
        """y = J_r^T x. J_r = Z (T^T J T) + E (Z zeroes the Dirichlet rows, E puts 1 on their
        diagonal), so J_r^T x = T^T J^T T (Z x) + E x (the adjoint solves, fem/sensitivity.py)."""
        if self._jr_current:
            self.red.Jr.multTranspose(x, y)
            return
        xz = x.copy()
        xz.getArray()[self.bc_idx] = 0.0
        self.red.T.mult(xz, self._wf)
        self.A.multTranspose(self._wf, self._yf)
        self.red.T.multTranspose(self._yf, y)
        ya = y.getArray()
        ya[self.bc_idx] += x.getArray(readonly=True)[self.bc_idx]
        del ya
        xz.destroy()

    def _restart_snes(self):
        last = self.xr.duplicate()
        self.xr.copy(last)  # reading a read-locked vector is allowed
        last_F = self.Fr.duplicate()
        self.Fr.copy(last_F)  # the failed stage's residual: largest_residual() reports from it
        self.snes.reset()
        self.xr, self.Fr = last, last_F
        self._set_callbacks()
        self._prebuilt = False

    def _operator(self):
        self._mf_x, self._mf_xp, self._mf_F = (self.xr.duplicate() for _ in range(3))
        op = PETSc.Mat().createPython(self.red.Jr.getSizes(), context=self, comm=self.red.comm)
        op.setUp()
        return op

    def release(self):
        """Free the PETSc objects (MUMPS factors, J, J_r) now, not at garbage collection:
        an abandoned mesh level would otherwise stay resident during the next one; and
        remove this solver's options from PETSc's global database."""
        for obj in (self.snes, self.b):
            if obj is not None:
                obj.destroy()
        if self.J is not None:
            self.J.destroy()
            self.J = None
        self.red.release()
        self._remove_options()

    def solve(self, xr0, max_it: int | None = None, stall: tuple[int, float] | None = None):
        """xr0: reduced initial guess (Dirichlet values are enforced in it); ``max_it``
        caps the Newton iterations of this solve only (default: snes_max_it); ``stall`` = (k, q)
        ends it as diverged once |F_k| > q |F_0| (stopping.StageTest.stall; default: no such test)."""
        xr0.getArray()[self.bc_idx] = self.bc_val
        xr0.copy(self.xr)
        if self.red.Jr is None:
            self.assemble_jacobian(self.xr)
            self._reduce()         # creates J_r: the symbolic PtAP, once per level
            self.snes.setJacobian(self._J, self._operator(), self.red.Jr)
            self._prebuilt = True  # SNES's first Jacobian is at this very x: reuse it
        self.history = []
        self._eta = None
        t0 = time.perf_counter()
        default_max_it = self.snes.getTolerances()[3]
        if max_it is not None:
            self.snes.setTolerances(max_it=min(max_it, default_max_it))
        self.test.stall = stall
        try:
            self.snes.solve(None, self.xr)
            reason = self.snes.getConvergedReason()
        except PETSc.Error as exc:
            if exc.__cause__ is not None:  # a Python exception in a callback (Ctrl-C, a bug)
                raise exc.__cause__ from None
            # the linear solver broke down (e.g. MUMPS on the factors of a zero-pivot LU):
            # report a failed stage. The aborted solve leaves its vectors read-locked and
            # its factors broken, so the SNES starts afresh with new vectors.
            reason = LINEAR_SOLVER_FAILURE
            self._restart_snes()
        finally:
            self.snes.setTolerances(max_it=default_max_it)
            self.test.stall = None
            # the KSP serves the tangent and sensitivity solves after Newton: not at a lagged step's eta
            self.snes.getKSP().setTolerances(rtol=float(self.options["ksp_rtol"]))
            self._mf = False  # ... with the operator of the assembled J (they assemble it)
        if reason < 0 and reason != LINEAR_SOLVER_FAILURE:
            # a failed stage can leave NaNs in J_r and in the MUMPS factors (measured after a
            # NaN residual: the next stage's first factorisation failed): the next stage
            # starts from a clean SNES
            self._restart_snes()
        self.t_solve = time.perf_counter() - t0
        self.set_state(self.xr)
        its = self.snes.getIterationNumber()
        return its, reason
