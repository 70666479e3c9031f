"""The FEM's fields for the field file (fieldfile.py) and its nodal arrays.

Every field of fieldfile.FIELDS the scene has is a UFL expression of the solution
(forms.split), interpolated into the Lagrange space of the solver's degree; its values
at the nodes, gathered from every rank, fill the structured grid of node columns x_i and
rows xi_j (a degree-2 mesh has the mid-edge nodes as extra columns and rows), the base
and surface rows being the mesh's own nodes. I and the segregation velocity are
evaluated with P + P_OUTPUT_FLOOR (P = 0 at the free surface, where both are infinite);
the field file writes their surface row as NaN. ``nodal_fields`` gives the structured
nodal arrays (x, xi, u, f) of the Solution (fields.npz, written by runs/folder.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem

from ..fieldfile import FIELD_FILE, write_fields
from ..model.closures import remainder
from ..solution import fraction_fields
from . import forms
from .columns import cluster_centres, nearest
from .problem import ChuteProblem
from .states import snapshot

P_OUTPUT_FLOOR = 1e-12


def expressions(pb: ChuteProblem) -> dict:
    """The output fields of ``pb``'s state as UFL expressions, by short name."""
    laws = pb.laws
    fl = forms.split(pb.w, pb.disc, laws, pb.model.kinematics)
    Pf = fl.P + P_OUTPUT_FLOOR
    out = {"u": fl.u, "P": fl.P, "gamma_dot": fl.gd,
           "I": laws.inertial_number(fl.gd, Pf, fl.rho_stress, ufl),
           "eta": laws.viscosity(fl.gd, fl.P, fl.rho_stress, ufl)}
    if fl.om is not None and pb.disc.scene != "segregation":
        out["v"] = fl.om + fl.xi * fl.hp * fl.u  # v = W + xi h' u (conservative transport keeps v_y)
    if fl.f is None:
        return out
    # a binary's heavy species as f and v_seg; a mixture of more species by name, every species
    if len(fl.f) == 1:
        species = [("", fl.f[0], laws.ratios[0])]
    else:
        species = list(zip((f"_{n}" for n in pb.model.mixture.names), (remainder(fl.f), *fl.f), (1.0, *laws.ratios)))
    for suffix, f, r in species:
        out["f" + suffix] = f
        # the species' density difference against the local mixture's (rho_stress is frozen in a segregation scene)
        out["v_seg" + suffix] = laws.segregation_velocity(r, fl.gd, Pf, fl.rho_stress, ufl) if fl.rho_stress is fl.rho \
            else -laws.segregation_coefficient(fl.gd, Pf, fl.rho_stress, r - fl.rho, ufl)
    return out


def _nodal_values(V, e) -> np.ndarray:
    """(x, xi, value) of expression ``e`` at the nodes of V this rank owns."""
    fn = fem.Function(V)
    e = ufl.as_ufl(e)
    if ufl.domain.extract_domains(e):
        fn.interpolate(fem.Expression(e, V.element.interpolation_points))
    else:  # a constant field (e.g. a prescribed uniform shear rate)
        fn.x.array[:] = float(e)
    n = V.dofmap.index_map.size_local
    return np.column_stack([V.tabulate_dof_coordinates()[:n, :2], fn.x.array[:n].real])


def structured_fields(pb: ChuteProblem) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(x, xi, {name: (len(x), len(xi))}): every output field at the node columns and rows, on every
    rank (collective)."""
    V = fem.functionspace(pb.mesh, ("Lagrange", pb.disc.degree))
    x = xi = None
    out = {}
    for name, e in expressions(pb).items():
        d = np.concatenate(pb.comm.allgather(_nodal_values(V, e)))
        if x is None:
            x, xi = cluster_centres(d[:, 0])[0], cluster_centres(d[:, 1])[0]
        grid = np.full((x.size, xi.size), np.nan)
        grid[nearest(d[:, 0], x), nearest(d[:, 1], xi)] = d[:, 2]
        out[name] = grid
    return x, xi, out


def write_field_file(pb: ChuteProblem, h: np.ndarray, folder: Path) -> list[str]:
    """fields.vtu (fieldfile.py) at the nodes, physical y = xi h(x); ``h``: the column heights at
    pb.red.xcol. Collective; rank 0 writes."""
    x, xi, fields = structured_fields(pb)
    if pb.comm.rank == 0:
        xi[0], xi[-1] = 0.0, 1.0  # the mesh's base and surface rows, exactly
        write_fields(Path(folder) / FIELD_FILE, x, xi, np.interp(x, pb.red.xcol, h), fields)
    return [FIELD_FILE]


def nodal_fields(pb: ChuteProblem, x) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(x, xi, {u, f_<name> of every species (and f, a binary's heavy fraction)}) of the reduced state
    ``x``: the nodal values as structured grids (collective; every rank gets them). A segregation
    scene's u is its prescribed flow at the nodes."""
    snap = snapshot(pb, x)
    comps, kin = pb.components, pb.model.kinematics
    if "u" in comps:
        fields = {"u": snap["comps"][comps.index("u")]}
    else:
        fields = {"u": kin.u(np.outer(np.ones_like(snap["x"]), snap["xi"]) * kin.h)}
    solved = [pb.disc.fraction_of(snap["comps"][comps.index(sp)]) for sp in pb.disc.species]
    if solved:
        fields |= fraction_fields(pb.model.mixture.names, solved)
    return snap["x"], snap["xi"], fields
