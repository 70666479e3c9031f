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
from ..parameters import PARAMETERS, law_names
from . import forms
from .columns import Reduction
from .discretisation import Discretisation
from .inlet_grid import InletColumn
from .jit import compile_form
from .mesh import Grid, create_mesh
from .parameters import ParameterFields, held_constants, law_value


class Coefficients:
    """The problem's parameters as they enter the forms: the density ratio r and the shear-rate floor
    delta as Constants that a continuation steps (``set_r``, ``set_delta``), the flux Q the
    constraint imposes (it follows r), every other law parameter a Constant (one compiled kernel
    serves all its values: a sweep compiles its forms once), and the case parameters asked for
    (``keys``) as DG0 fields, so that the forms can be differentiated in them (fem/parameters.py)."""

    def __init__(self, mesh, model: ChuteModel, inlet_column: InletColumn, keys: tuple[str, ...] = ()):
        laws = model.laws
        self.inlet_column = inlet_column
        self.r_target, self.delta_target = laws.r, laws.delta
        self.fields = ParameterFields(mesh, law_names(keys) + ("Q",)) if keys else None
        fields = self.fields.fields if self.fields else {}
        self.r_c = fields["r"] if "r" in fields else fem.Constant(mesh, PETSc.ScalarType(laws.r))
        self.Q_c = fields["Q"] if "Q" in fields else fem.Constant(mesh, PETSc.ScalarType(0.0))
        self.delta_c = fem.Constant(mesh, PETSc.ScalarType(laws.delta))
        self.constants = held_constants(mesh, laws, exclude=(*fields, "r"))
        base = self.fields.laws(laws) if self.fields else laws
        held = {"delta": self.delta_c, **self.constants, **({"r": self.r_c} if model.scene == "coupled" else {})}
        self.laws = forms.with_parameters(base, **held)  # the laws the forms read (UFL coefficients)
        self.set_r(self.r_target)

    @property
    def r(self) -> float:
        return self._r

    @property
    def delta(self) -> float:
        return float(self.delta_c.value)

    def set_delta(self, delta: float) -> None:
        self.delta_c.value = float(delta)

    def set_r(self, r: float) -> None:
        """Density ratio r, and with it the flux the constraint imposes (inlet_grid.InletColumn.flux)."""
        self._r = float(r)
        _assign(self.r_c, self._r)
        _assign(self.Q_c, self.inlet_column.flux(float(r)))

    def take(self, model: ChuteModel, inlet_column: InletColumn) -> None:
        """The values of another model of the same scene (new parameter values), targets included."""
        laws = model.laws
        if self.fields is not None:
            self.fields.set_laws(laws)
        for n, c in self.constants.items():
            c.value = law_value(laws, n)
        self.inlet_column = inlet_column
        self.r_target = laws.r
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
        F_ufl = forms.residual(w, self.laws, self.coefficients.Q_c, disc, self.facet_tags, model.kinematics)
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
        P = K phi h m), and a nodal f above -1/(r - 1) at the target r (f itself the unknown: the
        mixture density 1 + (r - 1) f is under a square root in mu(I); the converged state of the
        monotone box scheme lies in [0, 1], its iterates need not)."""
        red, comps, idx, low = self.red, self.components, [], []
        if "m" in comps:
            below = np.flatnonzero(red.coords_own[:, 1] < 1.0 - 1e-10)
            idx.append(red.red_local(below, comps.index("m")))
            low.append(np.zeros(below.size))
        r_target = self.coefficients.r_target
        if "f" in comps and r_target > 1.0:
            nodes = np.arange(red.n_own)
            idx.append(red.red_local(nodes, comps.index("f")))
            low.append(np.full(nodes.size, -1.0 / (r_target - 1.0)))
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
        """The flux the constraint imposes at density ratio r."""
        return self.coefficients.inlet_column.flux(r)

    def flux_derivative(self, key: str) -> float:
        """dQ/d(key) of the flux the constraint imposes (inlet_grid.InletColumn.flux_derivative)."""
        p = PARAMETERS[key]
        tangent = inlet_tangent(self.model.inlet, p.inlet) if p.inlet else None
        return self.coefficients.inlet_column.flux_derivative(
            tangent, self.r, dphi=1.0 if p.law == "phi" else 0.0, dr=1.0 if p.law == "r" else 0.0)

    def dirichlet_derivative(self, key: str) -> np.ndarray:
        """d/d(key) of the Dirichlet values (aligned with ``bc_idx``)."""
        return self._dirichlet(tangent=inlet_tangent(self.model.inlet, PARAMETERS[key].inlet))[1]

    def update(self, model: ChuteModel) -> None:
        """Take the values of ``model``, a model of the same scene, transport and chute whose parameters
        differ (a calibration's next point): the parameter values, the inlet data, the flux Q and the
        Dirichlet values change; mesh, forms and solver stay (no recompilation)."""
        old = self.model
        same = (model.scene, model.transport, model.length) == (old.scene, old.transport, old.length)
        if not same or (model.inlet.f is None) != (old.inlet.f is None):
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
        sp = self.disc.species
        if sp is not None:
            f_in = kin.f_inlet(X[at_inlet, 1] * kin.h) if kin else inlet.f(X[at_inlet, 1] * h0)
            idx += list(red.red_local(at_inlet, comps.index(sp)))
            val += list(self.disc.species_values(f_in) if t is None
                        else self.disc.species_derivative(f_in) * t.f(X[at_inlet, 1]))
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
