"""Derived fields at the cell centres of every station, and the ParaView file.

Cell-centre values (the unknowns of the finite-volume column) are written as
point data of a structured grid in physical coordinates (x, y = xi h(x)):
one grid line per station, one point per cell centre. No value is invented at
xi = 0 or 1.

    P   = K phi h m(xi_j),  m(xi_j) = m_{j+1/2} + rho_j dxi_j / 2
    gd  = (du/dxi)/h by the grid's three-point difference (base node u_b)
    I, eta, v_seg from physics.Laws (frozen kinematics for a segregation scene)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .column import Column, w_flux_faces


def station_fields(col: Column, z: np.ndarray, kinematics=None) -> dict[str, np.ndarray]:
    """u, f, P, gd, I, eta, v_seg (and rho) at the cell centres of one station z."""
    g, laws = col.grid, col.laws
    u, f, rho, m, h = col.state(z)
    h = float(np.asarray(h).reshape(-1)[0])
    if col.scene == "segregation":
        y = g.xi * h
        rho_c = np.full(g.n, kinematics.rho_T)
        P, gd, eta = kinematics.P(y), kinematics.gd(y), kinematics.viscosity(y)
        S = laws.segregation_from_viscosity(eta)
        return {"u": np.asarray(u, float), "f": f, "P": P, "gd": gd, "I": laws.inertial_number(gd, P, rho_c),
                "eta": eta, "v_seg": -S * (1.0 - f), "rho": rho_c}
    m_up = np.concatenate([m[1:], [0.0]])
    P = laws.K * laws.phi * h * (m_up + 0.5 * rho * g.dxi)
    gd = g.ddxi_u_batched(u, col.slip) / h
    out = {"u": u, "P": P, "gd": gd, "I": laws.inertial_number(gd, P, rho), "eta": laws.viscosity(gd, P, rho)}
    if "w" in col.names:
        # mapped vertical velocity W at the faces (conservative transport); at the centres the face mean
        W = w_flux_faces(np.asarray(col.split(z)[0]["w"], float))
        out["W"] = 0.5 * (W[:-1] + W[1:])
    if f is not None:
        out["f"] = f
        out["v_seg"] = laws.segregation_velocity(f, gd, P, rho)
        out["rho"] = rho
    return out


def write_structured(path: Path, x: np.ndarray, Y: np.ndarray, fields: dict[str, np.ndarray]) -> None:
    """A .vts structured grid: points (x_i, Y[i, j]); fields[name] of shape (stations, points)."""
    import pyvista as pv

    X = np.repeat(np.asarray(x, float)[:, None], Y.shape[1], axis=1)
    grid = pv.StructuredGrid(X[:, :, None], Y[:, :, None], np.zeros_like(X)[:, :, None])
    for name, arr in fields.items():
        grid.point_data[name] = np.ascontiguousarray(np.asarray(arr, float)[:, :, None]).ravel(order="F")
    grid.save(str(path))


def write_vts(path: Path, col: Column, x: np.ndarray, zs: np.ndarray, kinematics=None) -> list[str]:
    """fields.vts: every station's fields at the cell centres, physical (x, y = xi h)."""
    per = [station_fields(col, z, kinematics) for z in zs]
    h = np.array([float(np.asarray(col.state(z)[4]).reshape(-1)[0]) for z in zs])
    Y = col.grid.xi[None, :] * h[:, None]
    fields = {name: np.array([p[name] for p in per]) for name in per[0]}
    write_structured(path, x, Y, {**fields, "xi": np.repeat(col.grid.xi[None, :], len(x), axis=0)})
    return [Path(path).name]
