r"""Exact derivatives of a converged FEM solution with respect to case parameters.

The discrete problem is R_r(x; p) = 0 (newton.py: T^T R(T x) off the Dirichlet rows, x - x_D(p)
on them). At a converged state x, for a parameter p (chutefem/parameters.py):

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

Linear solves: the Newton solver's ``linear_solve`` at the converged state (J_r applied through the
full Jacobian assembled there, GMRES preconditioned by the last LU factors, J_r factorised at the
state when they are too far from it), to SOLVE_RTOL. Transposed solves use the transposed solve of
the same MUMPS factors.

``tangent`` (dx/dp for one key) is the general piece: a continuation predictor in any
parameter (e.g. r) is ``x + dp * tangent(...)``.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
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

from ..model.mixture import species_fields
from ..parameters import parameter_of
from .columns import nearest
from .diagnostics import Columns, heights, profiles_from
from .jit import compile_form
from .newton import NewtonSolver

SOLVE_RTOL = 1e-14   # relative (true) residual of every tangent and adjoint solve (forward and adjoint agree
# to ~5e-14 with it)
COMPLEX_STEP = 1e-30
MOMENT_KEYS = ("f_mean", "xif_mean")  # per solved species (f_mean, f_mean2, ...: forms.column_forms)


def column_keys(n_species: int) -> list[str]:
    """The column integrals the outputs read besides h: U, and the moments of every solved species."""
    return ["U", *(k for base in MOMENT_KEYS for k in species_fields(n_species, base))]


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
    """Derivatives of the outputs of the converged solver ``nw`` (its problem built with ``parameters``)."""

    def __init__(self, nw: NewtonSolver):
        pb = nw.problem
        fields = pb.coefficients.fields
        if fields is None:
            raise ValueError("the problem holds no parameter fields: build it with ChuteProblem(parameters=...)")
        self.nw, self.pb, self.cost = nw, pb, Cost()
        t0 = time.perf_counter()
        self.columns_of = Columns(pb)
        V, V1, V0 = pb.V, self.columns_of.V1, fields.V0
        # dR/dp . v for a direction v of parameter space (one field per parameter and Q)
        self._dirs = {n: fem.Function(V0, name=f"d_{n}") for n in fields.fields}
        dR = sum(ufl.derivative(pb.F_ufl, f, self._dirs[n]) for n, f in fields.fields.items())
        self._dR = _compiled(dR)
        cols = self.columns_of.forms_ufl(ufl.TestFunction(V1))
        self._keys = column_keys(len(pb.disc.species))  # the column integrals the outputs read (besides h)
        self._check_no_parameters(cols, fields)
        self._weight = self.columns_of.sums(compile_form(cols["weight"]))
        self._dw = fem.Function(V, name="dw")
        self._c = {k: fem.Function(V1, name=f"c_{k}") for k in self._keys}
        self._col_of_dof = nearest(V1.tabulate_dof_coordinates()[:, 0], pb.red.xcol)
        self.cost.compile_s = time.perf_counter() - t0
        self._inside = False
        self._columns = None

    @functools.cached_property
    def _dC(self) -> dict:
        """The column integrals' derivative in the state direction dw (forward mode; compiled once)."""
        t0 = time.perf_counter()
        cols = self.columns_of.forms_ufl(ufl.TestFunction(self.columns_of.V1))
        out = {k: _compiled(ufl.derivative(cols[k], self.pb.w, self._dw)) for k in self._keys}
        self.cost.compile_s += time.perf_counter() - t0
        return out

    @functools.cached_property
    def _grad(self):
        """sum_k of the gradients of the column integrals k weighted per column by c_k (adjoint
        right-hand sides; compiled once)."""
        t0 = time.perf_counter()
        pb, v = self.pb, ufl.TestFunction(self.pb.V)
        out = _compiled(sum(ufl.derivative(self.columns_of.forms_ufl(self._c[k])[k], pb.w, v) for k in self._keys))
        self.cost.compile_s += time.perf_counter() - t0
        return out

    @contextlib.contextmanager
    def at_state(self):
        """Derivatives at the solver's current (converged) state: the per-column data are kept within
        the block (where the state cannot change), and what the linear solves cost is counted.
        Re-entrant."""
        if self._inside:
            yield
            return
        self._inside, self._columns = True, None
        before = dataclasses.replace(self.nw.stats)
        try:
            yield
        finally:
            after = self.nw.stats
            self.cost.solves += after.linear_solves - before.linear_solves
            self.cost.transposed_solves += after.transposed_solves - before.transposed_solves
            self.cost.krylov_iterations += after.krylov_iterations - before.krylov_iterations
            self.cost.factorisations += after.factorisations - before.factorisations
            self._inside, self._columns = False, None  # of this state only

    def release(self) -> None:
        """Free the column sums' matrices (the solver is the caller's to release)."""
        self.columns_of.release()

    def _check_no_parameters(self, cols, fields) -> None:
        """The outputs' column integrals hold the state only (u, f, xi): do/dp has no explicit part."""
        params = set(fields.fields.values())
        for k in self._keys:
            if k in cols and params & set(cols[k].coefficients()):
                raise ValueError(f"column integral {k} holds a parameter field: its explicit derivative is missing")

    # -- the residual's derivative ----------------------------------------------------------
    def residual_derivative(self, key: str):
        """dR_r/d(key) at the state, a reduced vector (per unit of the case's value of key)."""
        pb, p = self.pb, parameter_of(self.pb.model, key)
        pb.expand(self.nw.x)  # the forms at the state
        for d in self._dirs.values():
            d.x.array[:] = 0.0
        for law, scale in p.laws.items():
            self._dirs[law].x.array[:] = scale
        if pb.disc.has_h:  # the flux constraint holds Q
            self._dirs["Q"].x.array[:] = pb.flux_derivative(key)
        b = _assemble(self._dR, pb.V)
        br = pb.red.create_reduced_vector()
        pb.red.restrict(b, br)
        b.destroy()
        br.getArray()[pb.bc_idx] = -pb.dirichlet_derivative(key)
        self.cost.assemblies += 1
        return br

    def tangent(self, key: str):
        """dx/d(key) at the converged state: J_r dx = -dR_r/dp (a reduced vector)."""
        with self.at_state():
            b = self.residual_derivative(key)
            b.scale(-1.0)
            x = self.nw.linear_solve(b, rtol=SOLVE_RTOL)
            b.destroy()
        return x

    # -- outputs ----------------------------------------------------------------------------
    def columns(self) -> dict:
        """Per-column h, U = int u dxi, f_mean, xif_mean of the current state (kept within
        ``at_state``, where the state cannot change)."""
        if self._columns is not None:
            return self._columns
        ci = self.columns_of.integrals(self.nw.x)
        cols = {"h": heights(self.pb, self.nw.x), **{k: ci[k] for k in self._keys}}
        if self._inside:
            self._columns = cols
        return cols

    def column_derivative(self, dx) -> dict:
        """The per-column data's derivative along the state direction dx (reduced vector)."""
        pb = self.pb
        pb.red.expand(dx, self._dw.x.petsc_vec)
        pb.expand(self.nw.x)  # the column integrals' derivatives at the state
        out = {"h": pb.red.gather_columns(dx) if pb.disc.has_h else np.zeros(pb.red.xcol.size)}
        for k, form in self._dC.items():
            out[k] = self.columns_of.sums(form) / self._weight if form is not None else np.zeros(pb.red.xcol.size)
            self.cost.assemblies += 1
        for k in self.columns():
            out.setdefault(k, np.zeros(pb.red.xcol.size))  # U of a prescribed flow: no state in it
        return out

    def outputs(self, requests, columns: dict | None = None) -> np.ndarray:
        """Values of ``requests`` [(quantity, x)] from per-column data (real or complex), computed
        as the profiles are: Profiles.from_integrals, then linear in x between columns."""
        c = self.columns() if columns is None else columns
        prof = profiles_from(self.pb, c["h"], c)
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
        pb.expand(self.nw.x)
        b = _assemble(self._grad, pb.V)
        gr = pb.red.create_reduced_vector()
        pb.red.restrict(b, gr)
        b.destroy()
        self.cost.assemblies += 1
        if pb.disc.has_h:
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
            lam = self.nw.linear_solve(g, transpose=True, rtol=SOLVE_RTOL)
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
