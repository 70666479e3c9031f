"""What a problem's state measures: column integrals, heights, the range of f, the largest residual.

Column integrals are taken with the flux constraint's own quadrature (Discretisation.column_rule:
Gauss-Lobatto in x, so a form tested by a column function reduces to its column's integral at
each node column), the integrals of f with the species rule (forms.column_forms), so that the flux
a problem imposes is the flux measured.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx)
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from petsc4py import PETSc

from ..model.mixture import species_fields
from ..solution import Profiles, SpeciesIntegrals
from . import forms
from .columns import Reduction
from .jit import compile_form
from .problem import ChuteProblem


class Columns:
    """Per-column integrals int_0^1 (.) dxi of a problem's state (all ranks get every column)."""

    def __init__(self, pb: ChuteProblem):
        self.pb = pb
        self.V1 = fem.functionspace(pb.mesh, ("Lagrange", pb.disc.degree))
        self.sum = Reduction(self.V1, has_h=True)
        self.forms = {k: compile_form(F) for k, F in self.forms_ufl(ufl.TestFunction(self.V1)).items()}

    def forms_ufl(self, lam) -> dict:
        """The UFL column integrals (forms.column_forms) of the state, tested by ``lam`` (a test function
        of the scalar space, or a Function of it: a weighted sum over the columns)."""
        pb = self.pb
        dxq, dxq_f = forms.column_measures(pb.mesh, pb.disc)
        fl = forms.split(pb.w, pb.disc, pb.laws, pb.model.kinematics)
        return forms.column_forms(fl, pb.laws, lam, dxq, dxq_f)

    def sums(self, form) -> np.ndarray:
        """Per-column sums T^T b of the vector b of the compiled ``form`` (tested by the scalar space's
        test function): one value per column, gathered (all ranks)."""
        b = fpetsc.create_vector(self.V1)
        br = self.sum.create_reduced_vector()
        fpetsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.sum.restrict(b, br)
        out = self.sum.gather_columns(br)
        b.destroy()
        br.destroy()
        return out

    def integrals(self, x) -> dict:
        """name -> per-column int_0^1 (.) dxi at the reduced state ``x`` (U, q, and with species per
        solved species q_H, f_mean, xif_mean: forms.column_forms)."""
        self.pb.expand(x)
        out = {k: self.sums(form) for k, form in self.forms.items()}
        weight = out.pop("weight")
        return {k: v / weight for k, v in out.items()}

    def release(self) -> None:
        self.sum.release()


def profiles_from(pb: ChuteProblem, h, cols: dict) -> Profiles:
    """The Profiles of per-column data: h and the column integrals ``cols`` (Columns.integrals; U, q and
    per solved species q_H.., f_mean.., xif_mean..; q and q_H may be absent, as in a derivative's)."""
    n, mixture = len(pb.disc.species), pb.model.mixture
    if not n:
        return Profiles.from_integrals(pb.red.xcol, h, cols["U"], cols.get("q"))
    fluxes = [cols[k] for k in species_fields(n, "q_H")] if "q_H" in cols else None
    return Profiles.from_integrals(pb.red.xcol, h, cols["U"], cols.get("q"), SpeciesIntegrals(
        fluxes, [cols[k] for k in species_fields(n, "f_mean")], [cols[k] for k in species_fields(n, "xif_mean")],
        mixture.names, mixture.ratios))


def heights(pb: ChuteProblem, x) -> np.ndarray:
    """h at every column of the reduced state ``x`` (a segregation scene: its prescribed height)."""
    if pb.disc.has_h:
        return pb.red.gather_columns(x)
    return np.full(pb.red.xcol.size, pb.model.kinematics.h)


def f_range(pb: ChuteProblem, x) -> tuple[float, float] | None:
    """(min f, max f) over the nodes and the solved species of the reduced state ``x``; None without species."""
    values = [pb.disc.fraction_of(pb.red.gather_component(x, pb.components.index(sp))[:, 2]) for sp in pb.disc.species]
    if not values:
        return None
    return float(min(f.min() for f in values)), float(max(f.max() for f in values))


def largest_residual(pb: ChuteProblem, Fr) -> str:
    """Where the residual ``Fr`` (a reduced vector) is largest: field, (x, xi), value (every rank)."""
    red, comps = pb.red, pb.components
    F = Fr.getArray(readonly=True)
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
    return max(pb.comm.allgather(best), key=lambda b: b[0])[1]
