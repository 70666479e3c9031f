r"""The marching solver's fields for the field file (fieldfile.py): cell centres plus base and surface.

The unknowns are cell-centre values; the field file also needs the base (xi = 0) and
the free surface (xi = 1), and takes them from the conditions and closures the
discretisation itself uses there (column.py), not from a fit:

========== ====================================== ======================================
field      base row (xi = 0)                      surface row (xi = 1)
========== ====================================== ======================================
u          u_b, the base node of the stencils     the top cell's three-point polynomial
                                                  (its one-sided u_xi stencil) at xi = 1
gamma_dot  du/dy of the quadratic through u_b      du/dy of the top cell's polynomial
           and the first two centres               at xi = 1
P          K phi h m(0), the solved overburden     0 (the stress-free surface)
f          the value for which the exclusion      f_N, the top cell's: the donor value with
           flux over the half cell below the       which the mesh-motion flux carries grains
           first centre vanishes (the no-flux      out through a receding surface (literally
           condition, in the scheme's own flux:    so for the zero_flux closure; the trace
           ln(f_i/f_j) = ln(f_i/f_j)_1 + Pe_ij     closure's t(f_N) is the fraction leaving,
           of every pair over the half cell)       not a surface value)
v          0 (W = 0 at the base)                  h' u (W = 0 at the surface; h' between
                                                  stations)
========== ====================================== ======================================

The inlet station is data, not a solved station (no flux condition holds there): its f
rows repeat the first and last cell values.

At the centres: P = K phi h m(xi_j), m(xi_j) = m_{j+1/2} + rho_j dxi_j / 2; gamma_dot =
(du/dxi)/h by the grid's three-point difference (base node u_b); v = W_j + xi_j h' u_j.
I, eta and v_seg follow from physics.Laws on every row (frozen kinematics in a
segregation scene); I and v_seg at the surface are NaN in the file (P = 0). Every row
above holds for each species: a binary's heavy one is f and v_seg, a mixture of more
species has f_<name> and v_seg_<name> of every species (species_of).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..fieldfile import FIELD_FILE, write_fields
from ..model.closures import peclet, remainder
from .column import Column, w_flux_faces


def _quadratic(nodes: np.ndarray, values: np.ndarray, at: float) -> tuple[float, float]:
    """(value, derivative) at ``at`` of the quadratic through three (node, value) pairs."""
    c = np.polyfit(nodes, values, 2)
    return float(np.polyval(c, at)), float(np.polyval(np.polyder(c), at))


def _base_fractions(col: Column, f1: tuple, mu0: float, m0: float, rho1: float) -> tuple:
    """The solved species' fractions at the base: zero exclusion flux of every pair between xi = 0
    and the first centre, ln(f_i/f_j)_0 = ln(f_i/f_j)_1 + Pe_ij, so f_i,0 = f_i,1 / sum_j f_j,1
    exp(-Pe_ij) (the binary's logit f_0 = logit f_1 + Pe); Pe over the half cell with m linear,
    slope -rho1, from m0 at the base. ``f1``: the solved species' first-centre values."""
    log_integral = -np.log1p(-rho1 * col.grid.xi[0] / m0) / rho1
    every, ratios = (remainder(f1), *f1), (1.0, *col.laws.ratios)
    return tuple(float(fi / sum(fj * np.exp(peclet(col.laws, mu0, log_integral, rj - ri))
                                for fj, rj in zip(every, ratios)))
                 for fi, ri in zip(f1, ratios[1:]))


def species_of(col: Column, f, names) -> list[tuple[str, np.ndarray, float]]:
    """(suffix, fraction, density ratio) of each output species: a binary's heavy one as f, v_seg; a
    mixture of more species every one by name (f_<name>, v_seg_<name>; ``names`` its species')."""
    if len(f) == 1:
        return [("", f[0], col.laws.ratios[0])]
    return list(zip((f"_{n}" for n in names), (remainder(f), *f), (1.0, *col.laws.ratios)))


def _fraction_rows(col: Column, f, base: tuple | None) -> tuple:
    """The solved species' rows: base value (``base``; None at the inlet: the first cell's), centres,
    the top cell's value at the surface."""
    base = base if base is not None else tuple(fk[0] for fk in f)
    return tuple(_rows(fk, b, fk[-1]) for fk, b in zip(f, base))


def _rows(centre: np.ndarray, base: float, surface: float) -> np.ndarray:
    return np.concatenate([[base], np.asarray(centre, float), [surface]])


def _velocity_rows(col: Column, u: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(u, gamma_dot) on the rows: base node, centres, surface (the module docstring)."""
    g, ub = col.grid, col.slip
    _, d0 = _quadratic(np.array([0.0, g.xi[0], g.xi[1]]), np.array([ub, u[0], u[1]]), 0.0)
    us, ds = _quadratic(g.xi[-3:], u[-3:], 1.0)
    gd = g.ddxi_u_batched(np.asarray(u, float), ub) / h
    return _rows(u, ub, us), _rows(gd, d0 / h, ds / h)


def station_fields(col: Column, z: np.ndarray, hprime: float = 0.0, kinematics=None,
                   inlet: bool = False, names=None) -> dict[str, np.ndarray]:
    """The output fields of one station z on the rows [0, xi_1 .. xi_N, 1]; ``hprime``: dh/dx there
    (for v under conservative transport); ``inlet``: z is the inlet station (data, not solved);
    ``names``: the species' (species_of)."""
    g, laws = col.grid, col.laws
    u, f, rho, m, h = col.state(z)
    h = float(np.asarray(h).reshape(-1)[0])
    u_rows, gd = _velocity_rows(col, np.asarray(u, float), h)
    if col.scene == "segregation":
        y = _rows(g.xi, 0.0, 1.0) * h
        P, gd, eta = kinematics.P(y), kinematics.gd(y), kinematics.viscosity(y)
        rho_rows = np.full(y.size, kinematics.rho_T)
        mu0 = kinematics.tau_over_depth(np.array([0.0]))[0] / (laws.K * laws.phi * kinematics.rho_T)
        base = None if inlet else _base_fractions(col, tuple(fk[0] for fk in f), mu0, kinematics.rho_T,
                                                   kinematics.rho_T)
        f_rows = _fraction_rows(col, f, base)
        rho_f = laws.rho(f_rows)  # the local mixture density sets each species' density difference
        out = {"u": u_rows, "P": P, "gamma_dot": gd}
        with np.errstate(divide="ignore", invalid="ignore"):
            out["I"] = laws.inertial_number(gd, P, rho_rows)
            out["eta"] = eta
            for suffix, fk, r in species_of(col, f_rows, names):
                out["f" + suffix] = fk
                out["v_seg" + suffix] = -laws.segregation_from_viscosity(r - rho_f, eta)
        return out
    m_up = np.concatenate([m[1:], [0.0]])
    P = _rows(laws.K * laws.phi * h * (m_up + 0.5 * rho * g.dxi), laws.K * laws.phi * h * m[0], 0.0)
    out = {"u": u_rows, "P": P, "gamma_dot": gd}
    f_rows, rho_rows = None, np.ones(P.size)
    if f is not None:
        gd_f, P_f, rho_f = col.faces_of_flow(np.asarray(u, float)[None], rho[None], m[None], np.array([h]))
        mu0 = laws.friction(gd_f[0, 0], P_f[0, 0], rho_f[0, 0])
        base = None if inlet else _base_fractions(col, tuple(fk[0] for fk in f), mu0, m[0], rho[0])
        f_rows = _fraction_rows(col, f, base)
        rho_rows = laws.rho(f_rows)
    if "w" in col.names:
        W = w_flux_faces(np.asarray(col.split(z)[0]["w"], float))
        out["v"] = _rows(0.5 * (W[:-1] + W[1:]) + g.xi * hprime * u, 0.0, hprime * u_rows[-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        out["I"] = laws.inertial_number(gd, P, rho_rows)
        out["eta"] = laws.viscosity(gd, P, rho_rows)
        for suffix, fk, r in species_of(col, f_rows, names) if f_rows is not None else ():
            out["f" + suffix] = fk
            out["v_seg" + suffix] = laws.segregation_velocity(r, gd, P, rho_rows)
    return out


def write_vtu(folder: Path, col: Column, x: np.ndarray, zs: np.ndarray, kinematics=None, names=None) -> list[str]:
    """fields.vtu (fieldfile.py) in ``folder``: every station's fields on the rows base, centres, surface;
    ``names``: the species' (a mixture of more than two species writes each by name)."""
    x = np.asarray(x, float)
    h = np.array([float(np.asarray(col.state(z)[4]).reshape(-1)[0]) for z in zs])
    hprime = np.gradient(h, x) if x.size > 1 else np.zeros_like(h)
    per = [station_fields(col, z, hp, kinematics, inlet=k == 0, names=names)
           for k, (z, hp) in enumerate(zip(zs, hprime))]
    fields = {name: np.array([p[name] for p in per]) for name in per[0]}
    write_fields(Path(folder) / FIELD_FILE, x, _rows(col.grid.xi, 0.0, 1.0), h, fields)
    return [FIELD_FILE]
