"""From a case to the discrete column problem and its inlet station.

The inlet profiles (inlet.py) are projected onto the cells as cell averages
(4-point Gauss per cell in y = xi h0). The midpoint-rule flux of the projected
column then differs from the inlet's Q (inlet.inlet_fluxes) by O(N^-2)
(exactly zero for the linear inlet with uniform f); u - u_b is rescaled by that
factor so that station 0 carries exactly the Q that every later station is held
to. The rescaling is within the discretisation error and is reported
(``inlet_flux_rescale`` in summary.json).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..case_model import build_model
from ..grids import read_msh
from ..model import quadrature
from ..model.chute import ChuteModel
from ..schema import Case
from .column import Column, Frozen
from .fluxes import overburden_log_integral
from .grid import XiGrid, grid_of_faces, make_grid


@dataclass
class Problem:
    column: Column
    z0: np.ndarray
    inlet_flux_rescale: float
    kinematics: object | None = None


def cell_averages(fn, grid: XiGrid, h: float, npts: int = 4) -> np.ndarray:
    rule = quadrature.legendre(npts)
    xi, _ = quadrature.on_interval(grid.faces[:-1, None], grid.faces[1:, None], rule)
    return (fn(xi * h) * rule[1]).sum(axis=1) / 2.0  # the mean: reference weights sum to 2


def build_problem(case: Case, model: ChuteModel | None = None, n: int | None = None,
                  grading: float | None = None) -> Problem:
    """The column and inlet station of ``case`` (its ``model``, built here when not given) on its
    numerics' cells (``n`` cells, surface ``grading``: a convergence study's override)."""
    model = model if model is not None else build_model(case)
    laws = model.laws
    num = case.numerics
    if num.mesh is not None and n is None and grading is None:
        grid = grid_of_faces(read_msh(num.mesh).xi_nodes())  # the mesh file's rows are the cell faces
    else:
        grid = make_grid(num.nxi if n is None else n, num.surface_grading if grading is None else grading)
    scene = model.scene
    if scene == "segregation":
        return _segregation_problem(model, grid)
    Q = model.Q
    st = model.inlet
    h0 = st.h0
    ub = st.slip
    u = cell_averages(st.u, grid, h0)
    f = tuple(cell_averages(fk, grid, h0) for fk in st.fractions) if st.fractions is not None else None
    rho = laws.rho(f) if f is not None else np.ones_like(u)
    qb = laws.phi * h0 * grid.integrate(rho * ub)
    qw = laws.phi * h0 * grid.integrate(rho * (u - ub))
    s = (Q - qb) / qw
    u = ub + s * (u - ub)
    u_scale = st.mean or Q / (laws.phi * h0 * float(grid.integrate(rho)))
    # Q_V: the inlet column's volume flux in the cells' midpoint rule, so that station 0
    # satisfies the conservative constraint exactly (as it does the mass flux Q)
    col = Column(scene, grid, laws, Q, ub, u_scale, transport=model.transport, QV=float(h0 * grid.integrate(u)),
                 surface_closure=case.numerics.surface_closure, groups=_groups(model))
    fields = {"u": u}
    if scene == "coupled":
        fields.update(zip(col.species, f))
        fields["m"] = col.overburden(f)
    if "w" in col.names:
        fields["w"] = np.zeros_like(u)  # W at the inlet is not used: only stations x > 0 are solved
    return Problem(col, col.join(fields, h0), float(s))


def _segregation_problem(model: ChuteModel, grid: XiGrid) -> Problem:
    laws, kin = model.laws, model.kinematics
    h = kin.h
    u = cell_averages(kin.u, grid, h)
    # same convention as the other scenes: the discrete column carries exactly Q
    s = kin.Q / (laws.phi * kin.rho_T * h * float(grid.integrate(u)))
    u = u * s
    f = tuple(cell_averages(fk, grid, h) for fk in kin.f_inlet)
    xf = grid.faces[1:-1]
    yf = xf * h
    gd = kin.gd(yf)
    mu = kin.tau_over_depth(yf) / (laws.K * laws.phi * kin.rho_T)  # tau/P of the frozen flow
    L = overburden_log_integral(kin.rho_T * (1.0 - xf), kin.rho_T, kin.rho_T, grid.dxi[:-1], grid.dxi[1:])
    frozen = Frozen(h=h, u=u, k=laws.diffusivity(gd) / (h * grid.dface), mu=mu, log_integral=L, rho_T=kin.rho_T)
    u_scale = float(grid.integrate(u))
    col = Column("segregation", grid, laws, kin.Q, float(kin.u(np.array([0.0]))[0]), u_scale, frozen=frozen,
                 transport=model.transport, groups=_groups(model))
    return Problem(col, col.join(dict(zip(col.species, f))), float(s), kinematics=kin)


def _groups(model: ChuteModel):
    """The species by density, for the surface closure (None without species)."""
    return model.mixture.groups() if model.mixture is not None else None
