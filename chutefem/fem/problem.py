"""One discrete chute problem: the forms, the boundary data and the parameters, on one mesh.

The unknowns of a scene live in one blocked Lagrange space (components of the same degree):
flow (u, H), coupled (u, species, m, H), segregation (species), named by
``Discretisation.components``. H is tied to the 1D column unknowns h_j by the extension in
columns.py, so the problem is posed on the reduced vector x: its residual is T^T R(T x) off the
Dirichlet rows and x - x_D on them (``residual``), its Jacobian the assembled form ``jacobian_form``
reduced by T (the solver's, newton.py). Dirichlet data: u = u0(xi h0) and the species unknown of
f0 at the inlet, u = u_b at the base, m = 0 at the free surface, W = 0 at the base (conservative
transport), h(0) = h0.

The problem solves nothing: a solver (newton.NewtonSolver) iterates on it, a strategy
(strategy.py) decides the starts, and diagnostics.py measures its state.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx)
import numpy as np
import ufl
import ufl.algorithms
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from ..model.chute import ChuteModel
from ..model.inlet import InletTangent, inlet_tangent
from ..model.mixture import ratios_at
from ..parameters import law_names, parameter_of, ratio_names
from . import forms
from .columns import Reduction
from .discretisation import Discretisation
from .inlet_grid import InletColumn
from .jit import compile_form
from .mesh import Grid, create_mesh
from .parameters import ParameterFields, held_constants, law_value


class Coefficients:
    """The problem's parameters as they enter the forms: the solved species' density ratios and the
    shear-rate floor delta as Constants that a continuation steps (``set_r``: the density contrast,
    the heaviest species' ratio, mixture.ratios_at; ``set_delta``), the flux Q the constraint imposes
    (it follows the ratios), every other law parameter a Constant (one compiled kernel serves all its
    values: a sweep compiles its forms once), and the case parameters asked for (``keys``) as DG0
    fields, so that the forms can be differentiated in them (fem/parameters.py)."""

    def __init__(self, mesh, model: ChuteModel, inlet_column: InletColumn, keys: tuple[str, ...] = ()):
        laws = model.laws
        self.inlet_column = inlet_column
        self.ratio_targets, self.delta_target = tuple(laws.ratios), laws.delta
        self.r_target = laws.r
        laws_of_keys = law_names([parameter_of(model, k) for k in keys])
        self.fields = ParameterFields(mesh, laws_of_keys + ("Q",)) if keys else None
        fields = self.fields.fields if self.fields else {}
        names = ratio_names(len(laws.ratios))
        self.r_c = tuple(fields[n] if n in fields else fem.Constant(mesh, PETSc.ScalarType(r))
                         for n, r in zip(names, laws.ratios))
        self.Q_c = fields["Q"] if "Q" in fields else fem.Constant(mesh, PETSc.ScalarType(0.0))
        self.delta_c = fem.Constant(mesh, PETSc.ScalarType(laws.delta))
        self.constants = held_constants(mesh, laws, exclude=(*fields, "r", *names))
        base = self.fields.laws(laws) if self.fields else laws
        held = {"delta": self.delta_c, **self.constants, **({"ratios": self.r_c} if model.scene == "coupled" else {})}
        self.laws = forms.with_parameters(base, **held)  # the laws the forms read (UFL coefficients)
        self.set_r(self.r_target)

    @property
    def r(self) -> float:
        """The density contrast of the continuation (the heaviest species' ratio)."""
        return self._r

    @property
    def ratios(self) -> tuple[float, ...]:
        """The solved species' density ratios now (ratios_at the contrast ``r``)."""
        return ratios_at(self.ratio_targets, self._r)

    @property
    def delta(self) -> float:
        return float(self.delta_c.value)

    def set_delta(self, delta: float) -> None:
        self.delta_c.value = float(delta)

    def set_r(self, r: float) -> None:
        """The density contrast r (the heaviest species' ratio; the binary's r): every ratio on the way
        from 1 to its target (mixture.ratios_at), and with them the flux the constraint imposes
        (inlet_grid.InletColumn.flux)."""
        self._r = float(r)
        ratios = ratios_at(self.ratio_targets, self._r)
        for c, value in zip(self.r_c, ratios):
            _assign(c, value)
        _assign(self.Q_c, self.inlet_column.flux(ratios))

    def take(self, model: ChuteModel, inlet_column: InletColumn) -> None:
        """The values of another model of the same scene (new parameter values), targets included."""
        laws = model.laws
        if self.fields is not None:
            self.fields.set_laws(laws)
        for n, c in self.constants.items():
            c.value = law_value(laws, n)
        self.inlet_column = inlet_column
        self.ratio_targets, self.r_target = tuple(laws.ratios), laws.r
        self.set_r(laws.r)


def _assign(c, value: float) -> None:
    """Set a Constant or a (DG0 parameter) Function to ``value``."""
    if isinstance(c, fem.Function):
        c.x.array[:] = value
    else:
        c.value = value


class ReducedProblem:
    """A nonlinear problem F(w) = 0 posed on the reduced vector x, w = T x (the reduction ``red``): the
    residual form ``F_ufl`` in the Function ``w`` and its exact Jacobian, compiled; the Dirichlet rows
    (local reduced indices ``bc_idx``, values ``bc_val``); the unknowns a Newton step must keep above a
    bound (``bounds``: local reduced indices, lower bounds) and the local reduced indices of each named
    field (``fields``: the stage test's physical step, the logit floor on g). What a NewtonSolver needs."""

    def __init__(self, w, F_ufl, red: Reduction, bc_idx, bc_val, bounds=None, fields: dict | None = None):
        self.w, self.F_ufl, self.red, self.comm = w, F_ufl, red, red.comm
        self.V = w.function_space
        self.residual_form = compile_form(F_ufl)
        dw = ufl.TrialFunction(self.V)
        self.jacobian_form = compile_form(ufl.algorithms.expand_derivatives(ufl.derivative(F_ufl, w, dw)))
        self.bc_idx = np.asarray(bc_idx, dtype=np.int32)
        self.bc_val = np.asarray(bc_val, dtype=float)
        empty = (np.zeros(0, dtype=np.int64), np.zeros(0))
        self._bounds = bounds if bounds is not None else empty
        self._fields = {k: np.asarray(v, dtype=np.int64) for k, v in (fields or {}).items()}
        self._b = fpetsc.create_vector(self.V)

    def bounded_unknowns(self) -> tuple[np.ndarray, np.ndarray]:
        """(local reduced indices, lower bounds) of the unknowns a Newton step keeps above a bound."""
        return self._bounds

    def field_dofs(self) -> dict:
        """name -> local reduced indices of every named field."""
        return self._fields

    def expand(self, x) -> None:
        """Expand the reduced vector ``x`` into the full field the forms read (before an assembly)."""
        self.red.expand(x, self.w.x.petsc_vec)

    def residual(self, x, Fr) -> None:
        """Fr = the reduced residual at x, Dirichlet rows x - x_D (the fields are left at x)."""
        self.expand(x)
        with self._b.localForm() as bl:
            bl.set(0.0)
        fpetsc.assemble_vector(self._b, self.residual_form)
        self._b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.red.restrict(self._b, Fr)
        xa = x.getArray(readonly=True)
        fa = Fr.getArray()
        fa[self.bc_idx] = xa[self.bc_idx] - self.bc_val
        del fa

    def unknowns(self) -> int:
        return int(self.red.nred_global)

    def release(self) -> None:
        """Free the reduction's matrices and the work vector."""
        self.red.release()
        self._b.destroy()


class ChuteProblem(ReducedProblem):
    """The discrete problem of ``model`` with the choices ``disc`` on ``grid`` (on ``comm``);
    ``parameters``: case keys (chutefem/parameters.py) held as fields, so that the problem can be
    differentiated in them (fem/sensitivity.py) and moved to new values of them (``update``)."""

    def __init__(self, model: ChuteModel, disc: Discretisation, grid: Grid, comm=MPI.COMM_WORLD,
                 parameters: tuple[str, ...] = ()):
        self.model, self.disc, self.grid = model, disc, grid
        self.parameters = tuple(parameters)
        self.mesh, self.facet_tags = create_mesh(grid, comm)
        ncomp = len(disc.components)
        V = fem.functionspace(self.mesh, ("Lagrange", disc.degree, (ncomp,) if ncomp > 1 else ()))
        w = fem.Function(V, name="state")
        self.red = Reduction(V, has_h=disc.has_h)
        self.coefficients = Coefficients(self.mesh, model, self._inlet_column(model), self.parameters)
        groups = model.mixture.groups() if model.mixture is not None else None
        F_ufl = forms.residual(w, self.laws, self.coefficients.Q_c, disc, self.facet_tags, model.kinematics, groups)
        super().__init__(w, F_ufl, self.red, *self._dirichlet(), self._bounds_of(), self._fields_of())

    @classmethod
    def of_case(cls, case, grid: Grid | None = None, comm=MPI.COMM_WORLD, parameters: tuple[str, ...] = ()):
        """The problem of a validated case on ``grid`` (default: the case's own, grids.case_grid)."""
        from ..case_model import build_model
        from .mesh import case_grid

        return cls(build_model(case), Discretisation.of_case(case), grid if grid is not None else case_grid(case),
                   comm, parameters)

    # -- views ----------------------------------------------------------------------------
    @property
    def laws(self):
        """The laws as the forms read them (parameters as Constants or fields)."""
        return self.coefficients.laws

    @property
    def r(self) -> float:
        return self.coefficients.r

    @property
    def delta(self) -> float:
        return self.coefficients.delta

    def set_r(self, r: float) -> None:
        self.coefficients.set_r(r)

    def set_delta(self, delta: float) -> None:
        self.coefficients.set_delta(delta)

    @property
    def components(self) -> tuple[str, ...]:
        return self.disc.components

    def _fields_of(self) -> dict:
        """name -> local reduced indices of every field (h: this rank's columns)."""
        red = self.red
        nodes = np.arange(red.n_own)
        out = {c: red.red_local(nodes, i) for i, c in enumerate(self.components) if c != "h"}
        if self.disc.has_h:
            out["h"] = red.h_local(np.arange(red.cstart, red.cend))
        return out

    def _bounds_of(self) -> tuple[np.ndarray, np.ndarray]:
        """(local reduced indices, lower bounds) of the unknowns whose residual needs them above a
        bound: h and the overburden m below the surface above 0 (the residual takes sqrt(P),
        P = K phi h m), and each solved species' nodal f_i above -1/((r_i - 1) n) at its target r_i,
        n the number of solved species (f itself the unknown: the mixture density
        1 + sum (r_i - 1) f_i, positive then, is under a square root in mu(I); the converged state of
        the monotone box scheme lies in [0, 1], its iterates need not)."""
        red, comps, idx, low = self.red, self.components, [], []
        if "m" in comps:
            below = np.flatnonzero(red.coords_own[:, 1] < 1.0 - 1e-10)
            idx.append(red.red_local(below, comps.index("m")))
            low.append(np.zeros(below.size))
        targets = self.coefficients.ratio_targets
        if self.disc.species_unknown == "f":
            nodes = np.arange(red.n_own)
            for name, r_target in zip(self.disc.species, targets):
                if r_target > 1.0:
                    idx.append(red.red_local(nodes, comps.index(name)))
                    low.append(np.full(nodes.size, -1.0 / (r_target - 1.0) / len(targets)))
        if self.disc.has_h:
            hi = red.h_local(np.arange(red.cstart, red.cend))
            idx.append(hi)
            low.append(np.zeros(hi.size))
        if not idx:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        return np.concatenate(idx), np.concatenate(low)

    # -- data ---------------------------------------------------------------------------------
    def _inlet_column(self, model: ChuteModel) -> InletColumn:
        return InletColumn(model.inlet, model.laws.phi, self.disc, self.grid.xi_nodes())

    def flux(self, r: float) -> float:
        """The flux the constraint imposes at the density contrast r (Coefficients.set_r)."""
        return self.coefficients.inlet_column.flux(ratios_at(self.coefficients.ratio_targets, r))

    def flux_derivative(self, key: str) -> float:
        """dQ/d(key) of the flux the constraint imposes (inlet_grid.InletColumn.flux_derivative)."""
        p = parameter_of(self.model, key)
        tangent = inlet_tangent(self.model.inlet, p.inlet, p.species) if p.inlet else None
        dratios = [p.laws.get(n, 0.0) for n in ratio_names(len(self.coefficients.ratio_targets))]
        return self.coefficients.inlet_column.flux_derivative(
            tangent, self.coefficients.ratios, dphi=p.laws.get("phi", 0.0), dratios=dratios)

    def dirichlet_derivative(self, key: str) -> np.ndarray:
        """d/d(key) of the Dirichlet values (aligned with ``bc_idx``)."""
        p = parameter_of(self.model, key)
        return self._dirichlet(tangent=inlet_tangent(self.model.inlet, p.inlet, p.species))[1]

    def update(self, model: ChuteModel) -> None:
        """Take the values of ``model``, a model of the same scene, transport and chute whose parameters
        differ (a calibration's next point): the parameter values, the inlet data, the flux Q and the
        Dirichlet values change; mesh, forms and solver stay (no recompilation)."""
        old = self.model
        same = (model.scene, model.transport, model.length) == (old.scene, old.transport, old.length)
        names = [m.mixture.names if m.mixture is not None else None for m in (model, old)]
        if not same or names[0] != names[1]:
            raise ValueError("update: the new model differs in scene, transport, chute length or species")
        self.model = model
        self.coefficients.take(model, self._inlet_column(model))
        self.bc_val[:] = self._dirichlet()[1]

    def _dirichlet(self, tol: float = 1e-10, tangent: InletTangent | None = None):
        """(local reduced indices, values) of the Dirichlet rows; with ``tangent`` (the inlet data's
        derivative, model/inlet.py) the values' derivative instead (the data are linear in u0, the
        slip, h0 and the species unknown of f0)."""
        red, comps, inlet, kin = self.red, self.components, self.model.inlet, self.model.kinematics
        X = red.coords_own
        at_inlet = np.flatnonzero(np.abs(X[:, 0]) < tol)
        base = np.flatnonzero(np.abs(X[:, 1]) < tol)
        surf = np.flatnonzero(np.abs(X[:, 1] - 1.0) < tol)
        idx, val = [], []
        h0, t = inlet.h0, tangent
        if "u" in comps:
            idx += list(red.red_local(at_inlet, 0))
            val += list(inlet.u(X[at_inlet, 1] * h0) if t is None else t.u(X[at_inlet, 1]))
            nb = np.setdiff1d(base, at_inlet)
            idx += list(red.red_local(nb, 0))
            val += [inlet.slip if t is None else t.slip] * nb.size
        profiles = kin.f_inlet if kin else inlet.fractions
        for k, sp in enumerate(self.disc.species):
            f_in = profiles[k](X[at_inlet, 1] * (kin.h if kin else h0))
            idx += list(red.red_local(at_inlet, comps.index(sp)))
            val += list(self.disc.species_values(f_in) if t is None
                        else self.disc.species_derivative(f_in) * t.fractions[k](X[at_inlet, 1]))
        if "m" in comps:
            idx += list(red.red_local(surf, comps.index("m")))
            val += [0.0] * surf.size
        if "om" in comps:  # W = 0 at the base (the kinematic condition at xi = 1 follows from the flux)
            idx += list(red.red_local(base, comps.index("om")))
            val += [0.0] * base.size
        if self.disc.has_h:
            hi = red.h_local([0])
            idx += list(hi)
            val += [h0 if t is None else t.h0] * hi.size
        return np.array(idx, dtype=np.int32), np.array(val, dtype=float)
