"""One discrete chute problem: mesh, blocked space, Dirichlet data, Newton, diagnostics.

The unknowns of a scene live in one blocked Lagrange space (components of the
same degree): flow (u, H), coupled (u, g, m, H), segregation (g). H is tied to
the 1D column unknowns h_j by the extension in columns.py. Dirichlet data are
imposed in the reduced space: u = u0(xi h0) and g = logit f0 at the inlet,
u = u_b at the base, m = 0 at the free surface, h(0) = h0.
"""

from __future__ import annotations

import resource

import dolfinx_solver  # noqa: F401  (before dolfinx)
import numpy as np
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc
from scipy.interpolate import RegularGridInterpolator

from ..model.inlet import InletTangent, inlet_state, inlet_tangent
from ..model.kinematics import prescribed_flow
from ..model.parameters import PARAMETERS, law_names
from ..model.physics import mixture_density
from ..schema import Case
from . import forms, inlet_grid
from .columns import Reduction, cluster_centres, nearest
from .jit import compile_form
from .mesh import Grid, create_mesh
from .newton import Constraints, ReducedNewton
from .parameters import ParameterFields, held_constants, law_value


def newton_options(case: Case) -> dict:
    """The case's overrides of newton.PETSC_OPTIONS: Newton's tolerance and cap, then the
    case's own numerics.petsc_options (which may not repeat those two: schema.py)."""
    n = case.numerics
    return {"snes_rtol": n.newton_rtol, "snes_max_it": n.newton_max_it, **n.petsc_options}


def _assign(c, value: float) -> None:
    """Set a Constant or a (DG0 parameter) Function to ``value``."""
    if isinstance(c, fem.Function):
        c.x.array[:] = value
    else:
        c.value = value


def _changed_keys(a: Case, b: Case) -> set[str]:
    """Dotted keys whose values differ between two cases (leaves of their dumps)."""
    def leaves(d, pre=""):
        out = {}
        for k, v in d.items():
            out.update(leaves(v, f"{pre}{k}.") if isinstance(v, dict) else {f"{pre}{k}": v})
        return out

    la, lb = leaves(a.model_dump(mode="json")), leaves(b.model_dump(mode="json"))
    return {k for k in la.keys() | lb.keys() if la.get(k) != lb.get(k)}


class ChuteProblem:
    """The discrete problem of ``case`` on ``spec``; ``r`` may be continued."""

    def __init__(self, case: Case, spec: Grid, comm=MPI.COMM_WORLD, prefix: str = "chute_", monitor=None,
                 parameters: tuple[str, ...] = ()):
        """``parameters``: case keys (model/parameters.py) held as fields, so that the problem can be
        differentiated in them (fem/sensitivity.py) and updated to new values of them (``update``)."""
        self.case, self.spec, self.comm = case, spec, comm
        self.parameters = tuple(parameters)
        self.scene = case.scene
        self.degree = case.numerics.degree
        self.scheme = case.species_scheme  # "box" | "galerkin" (auto resolved by the case)
        self.mesh, self.facet_tags = create_mesh(spec, comm)
        self.transport = case.model.transport
        self.disc = forms.Discretisation.of_case(case)
        self.species = self.disc.species_unknown  # "g" (logit f) | "f"
        self.comps = forms.components(self.scene, self.transport, self.species, self.scheme)
        ncomp = len(self.comps)
        shape = (ncomp,) if ncomp > 1 else ()
        self.V = fem.functionspace(self.mesh, ("Lagrange", self.degree, shape))  # the blocked space
        self.w = fem.Function(self.V, name="state")
        self.has_h = self.scene != "segregation"
        self.red = Reduction(self.V, has_h=self.has_h)
        self.inlet = inlet_state(case)
        self.kin = prescribed_flow(case) if self.scene == "segregation" else None
        # continuation parameter (density ratio) and the flux it implies
        base_laws = case.laws()
        self.r_target = base_laws.r
        # fields (differentiable) for the parameters asked for, numbers and Constants otherwise
        self.fields = ParameterFields(self.mesh, law_names(parameters) + ("Q",)) if parameters else None
        fields = self.fields.fields if self.fields else {}
        self.r_c = fields["r"] if "r" in fields else fem.Constant(self.mesh, PETSc.ScalarType(base_laws.r))
        self.Q_c = fields["Q"] if "Q" in fields else fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        laws = self.fields.laws(base_laws) if self.fields else base_laws
        # the shear-rate floor of the regularisation, continued by strategy.regularisation_continuation
        self.delta_target = base_laws.delta
        self.delta_c = fem.Constant(self.mesh, PETSc.ScalarType(base_laws.delta))
        # every other law parameter a Constant: one compiled kernel serves all its values (as
        # numbers baked into the kernels, each new theta or mu_s of a sweep compiled the forms
        # anew: ~2.5 s a point on the default case, more than its solve)
        self.constants = held_constants(self.mesh, base_laws, exclude=(*fields, "r"))
        params = {"delta": self.delta_c, **self.constants, **({"r": self.r_c} if self.scene == "coupled" else {})}
        self.laws = forms.with_parameters(laws, **params)
        self._fluxes_per_r()
        self.set_r(self.r_target)
        self.F_ufl = forms.residual(self.w, self.laws, self.Q_c, self.disc, self.facet_tags, self.kin)
        bc_idx, bc_val = self._dirichlet()
        positive, lower = self._bounded_unknowns()
        self.newton = ReducedNewton(self.w, self.F_ufl, self.red,
                                    Constraints(bc_idx, bc_val, positive, self._field_unknowns(), lower),
                                    prefix=prefix, options=newton_options(case), monitor=monitor)
        self._column_forms()

    # -- data -----------------------------------------------------------------
    def _fluxes_per_r(self):
        """Q(r) = Q_vol + (r - 1) Q_f of the DISCRETE inlet column (the Dirichlet data as FE
        functions, integrated with the column rule), so that the flux every column must
        carry is the one the inlet column carries: Q_vol = phi h0 int u_I, Q_f = phi h0 int f_I u_I.
        (A tabulated profile's interpolant differs from the profile by ~1e-4 in flux.)"""
        h0 = self.inlet.h0
        f = self.inlet.f
        qv, qf = self._inlet_column(lambda xi: self.inlet.u(xi * h0),
                                    None if f is None else lambda xi: forms.species_values(f(xi * h0), self.species))
        phi = self.case.material.solids_fraction
        self._Q_vol, self._Q_f = phi * h0 * qv, phi * h0 * qf

    def _inlet_column(self, u_at, s_at=None) -> tuple:
        """(int_0^1 u_I dxi, int_0^1 f_I u_I dxi) of the inlet column whose nodal u and species
        unknown are ``u_at(xi)``, ``s_at(xi)`` (inlet_grid.column_integrals; complex-safe)."""
        return inlet_grid.column_integrals(u_at, s_at, self.species, self.spec.xi_nodes(), self.degree, self.scheme,
                                           self.transport)

    def flux_derivative(self, key: str) -> float:
        """dQ/d(key) of the flux the constraint imposes (``flux``): Q = phi h0 (q_v + (r - 1) q_f)
        (paper; phi h0 q_v conservative) differentiated exactly, the inlet column's integrals
        q_v, q_f by a complex step of their nodal data (the inlet tangent, model/inlet.py)."""
        p = PARAMETERS[key]
        phi, h0, r = self.case.material.solids_fraction, self.inlet.h0, self.r
        qv, qf = self._Q_vol / (phi * h0), self._Q_f / (phi * h0)
        dqv = dqf = 0.0
        if p.inlet:
            t = inlet_tangent(self.case, key)
            step = 1e-30  # complex step: the derivative to round-off, no cancellation
            u_at = lambda xi: self.inlet.u(xi * h0) + 1j * step * t.u(xi)
            g_at = None
            if self.inlet.f is not None:
                sp = self.species
                g_at = lambda xi: (forms.species_values(self.inlet.f(xi * h0), sp)
                                   + 1j * step * forms.species_derivative(self.inlet.f(xi * h0), sp) * t.f(xi))
            cv, cf = self._inlet_column(u_at, g_at)
            dqv, dqf = np.imag(cv) / step, np.imag(cf) / step
            dh0 = t.h0
        else:
            dh0 = 0.0
        dphi = 1.0 if p.law == "phi" else 0.0
        if self.transport == "conservative":
            return dphi * h0 * qv + phi * dh0 * qv + phi * h0 * dqv
        dr = 1.0 if p.law == "r" else 0.0
        q = qv + (r - 1.0) * qf
        return dphi * h0 * q + phi * dh0 * q + phi * h0 * (dqv + (r - 1.0) * dqf + dr * qf)

    def flux(self, r: float) -> float:
        """The flux the constraint imposes: mass flux (paper), volume flux (conservative)."""
        if self.transport == "conservative":
            return self._Q_vol  # phi int u h (the constraint carries phi either way)
        return self._Q_vol + (r - 1.0) * self._Q_f

    @property
    def delta(self) -> float:
        return float(self.delta_c.value)

    def set_delta(self, delta: float) -> None:
        self.delta_c.value = float(delta)

    def set_r(self, r: float) -> None:
        self.r = float(r)
        _assign(self.r_c, self.r)
        _assign(self.Q_c, self.flux(self.r))

    def update(self, case: Case) -> None:
        """Take the values of ``case``, which may differ from this problem's case in its parameters
        only (a calibration's next point): the parameter fields, the inlet data, the flux Q and the
        Dirichlet values change; mesh, forms and solver stay (no recompilation)."""
        changed = _changed_keys(self.case, case)
        if not changed <= set(self.parameters):
            raise ValueError(f"update: {sorted(changed - set(self.parameters))} are not parameters of this problem")
        self.case, self.inlet = case, inlet_state(case)
        laws = case.laws()
        if self.fields is not None:
            self.fields.set_laws(laws)
        for n, c in self.constants.items():
            c.value = law_value(laws, n)
        self.r_target = laws.r
        self._fluxes_per_r()
        self.set_r(self.r_target)
        self.newton.bc_val[:] = self._dirichlet()[1]

    def _dirichlet(self, tol: float = 1e-10, tangent: InletTangent | None = None):
        """(local reduced indices, values) of the Dirichlet rows; with ``tangent`` (the inlet data's
        derivative, model/inlet.py) the values' derivative instead (the data are linear in u0,
        the slip, h0 and g = logit f0)."""
        red = self.red
        X = red.coords_own
        inlet = np.flatnonzero(np.abs(X[:, 0]) < tol)
        base = np.flatnonzero(np.abs(X[:, 1]) < tol)
        surf = np.flatnonzero(np.abs(X[:, 1] - 1.0) < tol)
        idx, val = [], []
        h0 = self.inlet.h0
        comps = self.comps
        t = tangent
        if "u" in comps:
            idx += list(red.red_local(inlet, 0))
            val += list(self.inlet.u(X[inlet, 1] * h0) if t is None else t.u(X[inlet, 1]))
            nb = np.setdiff1d(base, inlet)
            idx += list(red.red_local(nb, 0))
            val += [self.case.base.slip_velocity if t is None else t.slip] * nb.size
        if self.species in comps:
            c = comps.index(self.species)
            f_in = self.kin.f_inlet(X[inlet, 1] * self.kin.h) if self.kin else self.inlet.f(X[inlet, 1] * h0)
            idx += list(red.red_local(inlet, c))
            val += list(forms.species_values(f_in, self.species) if t is None
                        else forms.species_derivative(f_in, self.species) * t.f(X[inlet, 1]))
        if "m" in comps:
            idx += list(red.red_local(surf, comps.index("m")))
            val += [0.0] * surf.size
        if "om" in comps:  # W = 0 at the base (the kinematic condition at xi = 1 follows from the flux)
            idx += list(red.red_local(base, comps.index("om")))
            val += [0.0] * base.size
        if self.has_h:
            hi = red.h_local([0])
            idx += list(hi)
            val += [h0 if t is None else t.h0] * hi.size
        return np.array(idx, dtype=np.int32), np.array(val, dtype=float)

    def dirichlet_derivative(self, key: str) -> np.ndarray:
        """d/d(key) of the Dirichlet values (aligned with newton.bc_idx)."""
        return self._dirichlet(tangent=inlet_tangent(self.case, key))[1]

    def _bounded_unknowns(self) -> tuple[np.ndarray, np.ndarray]:
        """(local reduced indices, lower bounds) of the unknowns that Newton steps keep above a
        bound: h and the overburden m below the surface above 0 (the residual takes sqrt(P),
        P = K phi h m), and a nodal f above -1/(r - 1) at the target r (f itself as the
        unknown: the mixture density 1 + (r - 1) f is under a square root in mu(I); the
        converged state of the monotone box scheme lies in [0, 1], its iterates need not)."""
        red, idx, low = self.red, [], []
        if "m" in self.comps:
            below = np.flatnonzero(red.coords_own[:, 1] < 1.0 - 1e-10)
            idx.append(red.red_local(below, self.comps.index("m")))
            low.append(np.zeros(below.size))
        if "f" in self.comps and self.r_target > 1.0:
            nodes = np.arange(red.n_own)
            idx.append(red.red_local(nodes, self.comps.index("f")))
            low.append(np.full(nodes.size, -1.0 / (self.r_target - 1.0)))
        if self.has_h:
            hi = red.h_local(np.arange(red.cstart, red.cend))
            idx.append(hi)
            low.append(np.zeros(hi.size))
        if not idx:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        return np.concatenate(idx), np.concatenate(low)

    def _field_unknowns(self) -> dict:
        """name -> local reduced indices of every field (h: this rank's columns)."""
        red = self.red
        nodes = np.arange(red.n_own)
        out = {c: red.red_local(nodes, i) for i, c in enumerate(self.comps) if c != "h"}
        if self.has_h:
            out["h"] = red.h_local(np.arange(red.cstart, red.cend))
        return out

    # -- initial guesses ------------------------------------------------------
    def naive_guess(self):
        """u, f: the inlet profiles extended along x (m consistent with f); h = h0."""
        red = self.red
        xr = red.create_reduced_vector()
        a = xr.getArray()
        X = red.coords_own
        comps = self.comps
        nonh = a[: red.nnon].reshape(-1, red.bs - red.nh)
        y, wq = self.inlet.column_quadrature()
        h0 = self.inlet.h0
        if "u" in comps:
            nonh[:, 0] = self.inlet.u(np.clip(X[:, 1], 0.0, 1.0) * h0)
        if self.species in comps:
            f_of = self.kin.f_inlet if self.kin else self.inlet.f
            hh = self.kin.h if self.kin else h0
            nonh[:, comps.index(self.species)] = forms.species_values(f_of(X[:, 1] * hh), self.species)
        if "m" in comps:
            fbar = float(np.dot(wq, self.inlet.f(y))) / h0
            nonh[:, comps.index("m")] = mixture_density(fbar, self.r) * (1.0 - X[:, 1])
        if self.has_h:
            a[red.nnon:] = h0
        del a
        return xr

    def snapshot(self, xr=None) -> dict:
        """The solution (or the reduced vector ``xr``) gathered as structured nodal grids (for mesh
        sequencing)."""
        red, xr = self.red, (self.newton.xr if xr is None else xr)
        out = {"x": red.xcol, "comps": []}
        if self.has_h:
            out["h"] = red.gather_columns(xr)
        for c in range(red.bs - red.nh):
            d = red.gather_component(xr, c)
            ix = nearest(d[:, 0], red.xcol)
            xi = cluster_centres(d[:, 1])[0]
            grid = np.full((red.xcol.size, xi.size), np.nan)
            grid[ix, nearest(d[:, 1], xi)] = d[:, 2]
            if np.isnan(grid).any():  # pragma: no cover - the mesh is structured by construction
                raise RuntimeError("solution snapshot is not a structured grid")
            out["comps"].append(grid)
            out["xi"] = xi
        return out

    def guess_from(self, snap: dict):
        """Interpolate a snapshot of the same scene (any mesh) as the initial guess."""
        red = self.red
        xr = red.create_reduced_vector()
        a = xr.getArray()
        X = red.coords_own.copy()
        X[:, 0] = np.clip(X[:, 0], snap["x"][0], snap["x"][-1])
        nonh = a[: red.nnon].reshape(-1, red.bs - red.nh)
        for c, grid in enumerate(snap["comps"]):
            interp = RegularGridInterpolator((snap["x"], snap["xi"]), grid, bounds_error=False, fill_value=None)
            nonh[:, c] = interp(X)
        if self.has_h:
            a[red.nnon:] = np.interp(red.xcol[red.cstart:red.cend], snap["x"], snap["h"])
        del a
        return xr

    def solve(self, xr0, max_it: int | None = None, stall: tuple[int, float] | None = None):
        return self.newton.solve(xr0, max_it=max_it, stall=stall)

    def release(self) -> None:
        """Free the solver's PETSc memory (call once the level's snapshot is taken)."""
        self.newton.release()

    # -- diagnostics ----------------------------------------------------------
    def _column_forms(self):
        """Column integrals with the flux constraint's own quadrature (see forms.column_rule)."""
        import ufl

        V1 = fem.functionspace(self.mesh, ("Lagrange", self.degree))
        self._colsum = Reduction(V1, has_h=True)
        self.V1 = V1
        self._col_forms = {k: compile_form(F) for k, F in self.column_forms_ufl(ufl.TestFunction(V1)).items()}

    def column_forms_ufl(self, lam) -> dict:
        """The UFL column integrals (forms.column_forms) of the state, tested by ``lam`` (a test
        function of the scalar space, or a Function of it: a weighted sum over the columns)."""
        dxq, dxq_f = forms.column_measures(self.mesh, self.degree, self.scheme, self.transport)
        fl = forms.split(self.w, self.scene, self.laws, self.kin, self.transport, self.species, self.scheme)
        return forms.column_forms(fl, self.laws, lam, dxq, dxq_f)

    def column_sums(self, form) -> np.ndarray:
        """Per-column sums T^T b of the vector b of the compiled ``form`` (tested by the scalar
        space's test function): one value per column, gathered (all ranks)."""
        b = fpetsc.create_vector(self.V1)
        br = self._colsum.create_reduced_vector()
        fpetsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._colsum.restrict(b, br)
        out = self._colsum.gather_columns(br)
        b.destroy()
        br.destroy()
        return out

    def column_integrals(self) -> dict:
        """name -> per-column int_0^1 (.) dxi, gathered (all ranks)."""
        out = {k: self.column_sums(form) for k, form in self._col_forms.items()}
        wgt = out.pop("weight")
        return {k: v / wgt for k, v in out.items()}

    def heights(self) -> np.ndarray:
        if self.has_h:
            return self.red.gather_columns(self.newton.xr)
        return np.full(self.red.xcol.size, self.kin.h)

    def f_range(self):
        if self.species not in self.comps:
            return None
        v = self.red.gather_component(self.newton.xr, self.comps.index(self.species))[:, 2]
        f = forms.fraction_of(v, self.species)
        return float(f.min()), float(f.max())

    def largest_residual(self) -> str:
        """Where the last Newton residual is largest: field, (x, xi), value (rank 0 reads)."""
        red = self.red
        F = self.newton.Fr.getArray(readonly=True)
        comps = self.comps
        best = (-1.0, "")
        if F.size:
            i = int(np.argmax(np.abs(F)))
            val = float(np.abs(F[i]))
            if i < red.nnon:
                node, c = divmod(i, red.bs - red.nh)
                x, xi = red.coords_own[node]
                where = f"{comps[c]} equation at x = {x:.4g}, xi = {xi:.3g}"
            else:
                where = f"flux constraint (h) at x = {red.xcol[red.cstart + i - red.nnon]:.4g}"
            finite = np.isfinite(val)
            best = (val if finite else np.inf, where + (f" (|R| = {val:.2e})" if finite else " (NaN/Inf)"))
        allbest = self.comm.allgather(best)
        return max(allbest, key=lambda b: b[0])[1]

    def unknowns(self) -> int:
        return int(self.red.nred_global)

    def peak_memory_mb(self) -> float:
        return self.comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.SUM)
