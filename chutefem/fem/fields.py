"""Fields for ParaView, in physical coordinates (the mesh mapped back to y = xi h(x)).

VTX (.bp, ADIOS2) carries the fields at the solver's degree; XDMF (+ HDF5)
carries them on Q1 (dolfinx writes XDMF functions only at the mesh degree).
Field names say their units (the scales of docs/model.md: velocity sqrt(g d),
stress rho_L g d, shear rate sqrt(g/d)). At the free surface P = 0, where I
and the segregation velocity are infinite, the output (only) evaluates them
with P + 1e-12. ``nodal_fields`` gives the structured nodal arrays (x, xi, u, f)
of the Solution (fields.npz, written by runs/folder.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem, io

from . import forms
from .problem import ChuteProblem
from .states import snapshot

P_OUTPUT_FLOOR = 1e-12
UNITS = {
    "u": "u [sqrt(g d)]", "f": "f [heavy volume fraction]", "P": "P [rho_L g d]", "gd": "shear_rate [sqrt(g/d)]",
    "I": "I [-]", "eta": "eta [rho_L d sqrt(g d)]", "v_seg": "v_seg_heavy [sqrt(g d)]",
    "v": "v_y [sqrt(g d)]",
}


def expressions(pb: ChuteProblem) -> dict:
    """The output fields of ``pb``'s state as UFL expressions, by short name."""
    laws = pb.laws
    fl = forms.split(pb.w, pb.disc, laws, pb.model.kinematics)
    Pf = fl.P + P_OUTPUT_FLOOR
    out = {"u": fl.u, "P": fl.P, "gd": fl.gd,
           "I": laws.inertial_number(fl.gd, Pf, fl.rho_stress, ufl),
           "eta": laws.viscosity(fl.gd, fl.P, fl.rho_stress, ufl)}
    if fl.om is not None and pb.disc.scene != "segregation":
        out["v"] = fl.om + fl.xi * fl.hp * fl.u  # v = W + xi h' u (conservative transport keeps v_y)
    if fl.f is not None:
        out["f"] = fl.f
        out["v_seg"] = laws.segregation_velocity(fl.f, fl.gd, Pf, fl.rho_stress, ufl)
    return out


def write_paraview(pb: ChuteProblem, h: np.ndarray, folder: Path) -> list[str]:
    """fields.bp (VTX, the solver's degree) and fields.xdmf/.h5 (Q1) in physical (x, y = xi h);
    ``h``: the column heights. Collective."""
    msh = pb.mesh
    exprs = expressions(pb)
    degree = pb.disc.degree
    spaces = {d: fem.functionspace(msh, ("Lagrange", d)) for d in sorted({degree, 1})}
    funcs = {}
    for d, V in spaces.items():
        funcs[d] = []
        for key, e in exprs.items():
            fn = fem.Function(V, name=UNITS[key])
            e = ufl.as_ufl(e)
            if ufl.domain.extract_domains(e):
                fn.interpolate(fem.Expression(e, V.element.interpolation_points))
            else:  # a constant field (e.g. a prescribed uniform shear rate)
                fn.x.array[:] = float(e)
            funcs[d].append(fn)
    X = msh.geometry.x
    xi_saved = X[:, 1].copy()
    X[:, 1] = xi_saved * np.interp(X[:, 0], pb.red.xcol, h)
    try:
        with io.VTXWriter(msh.comm, str(Path(folder) / "fields.bp"), funcs[degree], engine="BP4") as vtx:
            vtx.write(0.0)
        with io.XDMFFile(msh.comm, str(Path(folder) / "fields.xdmf"), "w") as xf:
            xf.write_mesh(msh)
            for fn in funcs[1]:
                xf.write_function(fn, 0.0)
    finally:
        X[:, 1] = xi_saved
    return ["fields.bp", "fields.xdmf", "fields.h5"]


def nodal_fields(pb: ChuteProblem, x) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(x, xi, {u, f}) of the reduced state ``x``: the nodal values as structured grids (collective;
    every rank gets them). A segregation scene's u is its prescribed flow at the nodes."""
    snap = snapshot(pb, x)
    comps, kin = pb.components, pb.model.kinematics
    if "u" in comps:
        fields = {"u": snap["comps"][comps.index("u")]}
    else:
        fields = {"u": kin.u(np.outer(np.ones_like(snap["x"]), snap["xi"]) * kin.h)}
    sp = pb.disc.species
    if sp is not None:
        fields["f"] = pb.disc.fraction_of(snap["comps"][comps.index(sp)])
    return snap["x"], snap["xi"], fields
