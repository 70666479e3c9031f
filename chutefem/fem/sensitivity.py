r"""Exact derivatives of a converged FEM solution with respect to case parameters.

The discrete problem is R_r(x; p) = 0 (newton.py: T^T R(T x) off the Dirichlet rows, x - x_D(p)
on them). At a converged state x, for a parameter p (model/parameters.py):

    J_r dx/dp = -dR_r/dp,   dR_r/dp = T^T (dR/dp + dR/dQ dQ/dp)  off the Dirichlet rows,
                                      -dx_D/dp                     on them,

dR/dp and dR/dQ from UFL (the parameters and Q are fields of the forms, fem/parameters.py:
one compiled form, the derivative in a direction of parameter space), dQ/dp and dx_D/dp from
the inlet data's derivative (ChuteProblem.flux_derivative, .dirichlet_derivative). An output o,
a quantity at a station x (solution.Profiles: linear in x between columns, a function of h and
the column integrals int u, int f, int xi f), has do/dp = grad o . dx/dp:

* forward (tangent): one solve per parameter, then every output from the derivatives of the
  column integrals (one vector assembly each);
* adjoint: J_r^T l = grad o, one transposed solve per output, then do/dp = -l . dR_r/dp for
  every parameter.

``sensitivities`` takes the one with fewer solves. The algebra after the column integrals
(centres of mass, interpolation between columns) is differentiated by a complex step of the
code that computes the profiles (Profiles), exact to round-off.

Linear solves: J_r at the converged state, applied matrix free (T^T J T from the full Jacobian
assembled there: the Newton solver's own operator), by GMRES preconditioned with the Newton
solver's last LU factors, which are of a J_r at most a few O(|F|) steps away, so a few
iterations reach SOLVE_RTOL; when one solve needs more than REFRESH_ITS (the lagged Newton's
last LU can be from its first step) or GMRES stalls, J_r at the state is factorised (once).
Transposed solves use the transposed solve of the same MUMPS factors.

``tangent`` (dx/dp for one key) is the general piece: a continuation predictor in any
parameter (e.g. r) is ``x + dp * tangent(...)``.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import time
from dataclasses import dataclass, field

import dolfinx_solver  # noqa: F401  (before dolfinx)
import numpy as np
import ufl
import ufl.algorithms
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from petsc4py import PETSc

from ..model.parameters import PARAMETERS
from ..solution import Profiles
from .columns import nearest
from .jit import compile_form

SOLVE_RTOL = 1e-14   # relative (true) residual of every tangent and adjoint solve (1e-13 left forward and
# adjoint 1.2e-11 apart with the box scheme's f unknown; 1e-14: 5.1e-14, no more factorisations)
SOLVE_MAX_IT = 40    # GMRES iterations before J_r at the state is factorised afresh
# A solve that needed more GMRES iterations than this factorises J_r at the state for the solves
# after it: the lagged Newton's LU can be from its first step (default case: 25 iterations per
# solve with it, 1-2 with the LU at the state; at 1000 x 100 a factorisation costs ~20 LU solves)
REFRESH_ITS = 10
COMPLEX_STEP = 1e-30
COLUMN_KEYS = ("U", "f_mean", "xif_mean")  # the column integrals the outputs read (besides h)


@dataclass
class Cost:
    """What the derivatives cost: linear solves (forward, transposed), GMRES iterations,
    factorisations, vector assemblies, wall time (s) and the one-off form compilation (s)."""

    mode: str = ""
    solves: int = 0
    transposed_solves: int = 0
    krylov_iterations: int = 0
    factorisations: int = 0
    assemblies: int = 0
    wall_s: float = 0.0
    compile_s: float = 0.0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class Result:
    """Outputs (quantity, x) x parameters: values (n_out,), derivatives (n_out, n_par), the cost."""

    requests: list
    keys: tuple
    values: np.ndarray
    derivatives: np.ndarray
    cost: Cost = field(default_factory=Cost)


def _compiled(form):
    """A UFL form compiled after expanding derivatives (None if that leaves it empty)."""
    form = ufl.algorithms.expand_derivatives(form)
    return None if form.empty() else compile_form(form)


def _assemble(form, V):
    """The vector of a compiled ``form`` (zero for None), reverse-scattered."""
    b = fpetsc.create_vector(V)
    if form is not None:
        fpetsc.assemble_vector(b, form)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


class Sensitivity:
    """Derivatives of the outputs of the converged problem ``pb`` (built with ``parameters``)."""

    def __init__(self, pb):
        if pb.fields is None:
            raise ValueError("the problem holds no parameter fields: build it with ChuteProblem(parameters=...)")
        self.pb, self.cost = pb, Cost()
        t0 = time.perf_counter()
        V, V1, V0 = pb.V, pb.V1, pb.fields.V0
        # dR/dp . v for a direction v of parameter space (one field per parameter and Q)
        self._dirs = {n: fem.Function(V0, name=f"d_{n}") for n in pb.fields.fields}
        dR = sum(ufl.derivative(pb.F_ufl, f, self._dirs[n]) for n, f in pb.fields.fields.items())
        self._dR = _compiled(dR)
        cols = pb.column_forms_ufl(ufl.TestFunction(V1))
        self._check_no_parameters(cols)
        self._keys = [k for k in COLUMN_KEYS if k in cols]
        self._weight = pb.column_sums(compile_form(cols["weight"]))
        self._dw = fem.Function(V, name="dw")
        self._c = {k: fem.Function(V1, name=f"c_{k}") for k in self._keys}
        self._col_of_dof = nearest(V1.tabulate_dof_coordinates()[:, 0], pb.red.xcol)
        self.cost.compile_s = time.perf_counter() - t0
        self._solver = None
        self._columns = None

    @functools.cached_property
    def _dC(self) -> dict:
        """The column integrals' derivative in the state direction dw (forward mode; compiled once)."""
        t0 = time.perf_counter()
        cols = self.pb.column_forms_ufl(ufl.TestFunction(self.pb.V1))
        out = {k: _compiled(ufl.derivative(cols[k], self.pb.w, self._dw)) for k in self._keys}
        self.cost.compile_s += time.perf_counter() - t0
        return out

    @functools.cached_property
    def _grad(self):
        """sum_k of the gradients of the column integrals k weighted per column by c_k (adjoint
        right-hand sides; compiled once)."""
        t0 = time.perf_counter()
        pb, v = self.pb, ufl.TestFunction(self.pb.V)
        out = _compiled(sum(ufl.derivative(pb.column_forms_ufl(self._c[k])[k], pb.w, v) for k in self._keys))
        self.cost.compile_s += time.perf_counter() - t0
        return out

    @contextlib.contextmanager
    def at_state(self):
        """Derivatives at the problem's current (converged) state: J there as the operator, the
        Newton solver's KSP set for tight GMRES, and restored afterwards (a later Newton solve,
        e.g. a calibration's next point, finds it as it was). Re-entrant."""
        if self._solver is not None:
            yield
            return
        self._columns = None
        self._solver = _StateSolver(self.pb.newton, self.cost)
        try:
            yield
        finally:
            self._solver.restore()
            self._solver = None
            self._columns = None  # of this state only

    def _check_no_parameters(self, cols) -> None:
        """The outputs' column integrals hold the state only (u, f, xi): do/dp has no explicit part."""
        params = set(self.pb.fields.fields.values())
        for k in COLUMN_KEYS:
            if k in cols and params & set(cols[k].coefficients()):
                raise ValueError(f"column integral {k} holds a parameter field: its explicit derivative is missing")

    # -- the residual's derivative ----------------------------------------------------------
    def residual_derivative(self, key: str):
        """dR_r/d(key) at the state, a reduced vector (per unit of the case's value of key)."""
        pb, p = self.pb, PARAMETERS[key]
        for d in self._dirs.values():
            d.x.array[:] = 0.0
        if p.law is not None:
            self._dirs[p.law].x.array[:] = p.scale
        if pb.has_h:  # the flux constraint holds Q
            self._dirs["Q"].x.array[:] = pb.flux_derivative(key)
        b = _assemble(self._dR, pb.V)
        br = pb.red.create_reduced_vector()
        pb.red.restrict(b, br)
        b.destroy()
        br.getArray()[pb.newton.bc_idx] = -pb.dirichlet_derivative(key)
        self.cost.assemblies += 1
        return br

    def tangent(self, key: str):
        """dx/d(key) at the converged state: J_r dx = -dR_r/dp (a reduced vector)."""
        with self.at_state():
            b = self.residual_derivative(key)
            b.scale(-1.0)
            x = self._solver.solve(b)
            b.destroy()
        return x

    # -- outputs ----------------------------------------------------------------------------
    def columns(self) -> dict:
        """Per-column h, U = int u dxi, f_mean, xif_mean of the current state (kept within
        ``at_state``, where the state cannot change)."""
        if self._columns is not None:
            return self._columns
        ci = self.pb.column_integrals()
        cols = {"h": self.pb.heights(), "U": ci["U"], **{k: ci[k] for k in ("f_mean", "xif_mean") if k in ci}}
        if self._solver is not None:
            self._columns = cols
        return cols

    def column_derivative(self, dx) -> dict:
        """The per-column data's derivative along the state direction dx (reduced vector)."""
        pb = self.pb
        pb.red.expand(dx, self._dw.x.petsc_vec)
        out = {"h": pb.red.gather_columns(dx) if pb.has_h else np.zeros(pb.red.xcol.size)}
        for k, form in self._dC.items():
            out[k] = pb.column_sums(form) / self._weight if form is not None else np.zeros(pb.red.xcol.size)
            self.cost.assemblies += 1
        for k in self.columns():
            out.setdefault(k, np.zeros(pb.red.xcol.size))  # U of a prescribed flow: no state in it
        return out

    def outputs(self, requests, columns: dict | None = None) -> np.ndarray:
        """Values of ``requests`` [(quantity, x)] from per-column data (real or complex), computed
        as the profiles are: Profiles.from_integrals, then linear in x between columns."""
        c = self.columns() if columns is None else columns
        zero = np.zeros_like(c["h"])
        prof = Profiles.from_integrals(self.pb.red.xcol, c["h"], c["U"], zero, None, c.get("f_mean"),
                                       c.get("xif_mean"))
        return np.array([prof.at(q, x) for q, x in requests])

    def output_derivative(self, requests, dcols: dict) -> np.ndarray:
        """d(outputs) along per-column data derivatives ``dcols`` (complex step)."""
        c = self.columns()
        return np.imag(self.outputs(requests, {k: c[k] + 1j * COMPLEX_STEP * dcols[k] for k in c})) / COMPLEX_STEP

    def output_gradient(self, request):
        """grad o (a reduced vector) of one output o = (quantity, x): the two columns around x,
        each of h and the column integrals perturbed by a complex step, chained through the
        column integrals' gradient (one assembly)."""
        pb, c = self.pb, self.columns()
        xcol = pb.red.xcol
        j0 = int(np.clip(np.searchsorted(xcol, request[1]) - 1, 0, xcol.size - 2))
        g = {k: np.zeros(xcol.size) for k in c}
        for k in c:
            for j in (j0, j0 + 1):
                pert = {kk: vv.astype(complex) for kk, vv in c.items()}
                pert[k][j] += 1j * COMPLEX_STEP
                g[k][j] = np.imag(self.outputs([request], pert)[0]) / COMPLEX_STEP
        for k, fn in self._c.items():
            fn.x.array[:] = (g[k] / self._weight)[self._col_of_dof]
        b = _assemble(self._grad, pb.V)
        gr = pb.red.create_reduced_vector()
        pb.red.restrict(b, gr)
        b.destroy()
        self.cost.assemblies += 1
        if pb.has_h:
            ga = gr.getArray()
            for j in (j0, j0 + 1):
                ga[pb.red.h_local([j])] += g["h"][j]
            del ga
        return gr

    # -- both modes -------------------------------------------------------------------------
    def forward(self, requests, keys) -> np.ndarray:
        """(n_out, n_par): one tangent solve per parameter."""
        D = np.zeros((len(requests), len(keys)))
        for i, key in enumerate(keys):
            dx = self.tangent(key)
            D[:, i] = self.output_derivative(requests, self.column_derivative(dx))
            dx.destroy()
        return D

    def adjoint(self, requests, keys) -> np.ndarray:
        """(n_out, n_par): one transposed solve per output."""
        dR = [self.residual_derivative(k) for k in keys]
        D = np.zeros((len(requests), len(keys)))
        for i, req in enumerate(requests):
            g = self.output_gradient(req)
            lam = self._solver.solve(g, transpose=True)
            D[i] = [-lam.dot(b) for b in dR]
            g.destroy()
            lam.destroy()
        for b in dR:
            b.destroy()
        return D

    def sensitivities(self, requests, keys, mode: str = "auto") -> Result:
        """Values and derivatives of ``requests`` [(quantity, x)] with respect to ``keys``;
        ``mode`` forward | adjoint | auto (the one with fewer linear solves; forward on a tie)."""
        if mode == "auto":
            mode = "forward" if len(keys) <= len(requests) else "adjoint"
        t0 = time.perf_counter()
        with self.at_state():
            D = (self.forward if mode == "forward" else self.adjoint)(list(requests), tuple(keys))
            values = self.outputs(requests)
        self.cost.mode = mode
        self.cost.wall_s += time.perf_counter() - t0
        return Result(list(requests), tuple(keys), values, D, copy.copy(self.cost))


class _StateSolver:
    """Linear solves with J_r at the converged state of a ReducedNewton (see the module docstring)."""

    def __init__(self, newton, cost: Cost):
        self.nw, self.cost = newton, cost
        newton.assemble_jacobian(newton.xr)
        self.ksp = newton.snes.getKSP()
        self._saved = self.ksp.getTolerances()
        newton.set_krylov(self.ksp, lagged=True, krylov=PETSc.KSP.Type.GMRES)
        self.ksp.setTolerances(rtol=SOLVE_RTOL, atol=0.0, max_it=SOLVE_MAX_IT)
        self.fresh = False  # the LU is of J_r at this state

    def _factorise(self) -> None:
        self.nw._reduce()
        self.cost.factorisations += 1
        self.fresh = True

    def solve(self, b, transpose: bool = False):
        x = b.duplicate()
        for attempt in range(2):
            x.set(0.0)
            (self.ksp.solveTranspose if transpose else self.ksp.solve)(b, x)
            its = self.ksp.getIterationNumber()
            self.cost.krylov_iterations += its
            if self.ksp.getConvergedReason() > 0:
                if its > REFRESH_ITS and not self.fresh:
                    self._factorise()
                break
            if attempt == 0:  # the factors are too far from the state: factorise J_r there
                self._factorise()
        else:
            raise RuntimeError(f"tangent solve did not converge (KSP reason {self.ksp.getConvergedReason()})")
        if transpose:
            self.cost.transposed_solves += 1
        else:
            self.cost.solves += 1
        return x

    def restore(self) -> None:
        rtol, atol, dtol, max_it = self._saved
        self.ksp.setTolerances(rtol=rtol, atol=atol, divtol=dtol, max_it=max_it)
