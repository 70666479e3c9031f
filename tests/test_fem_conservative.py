"""model.transport = conservative in the FEM (docs/model.md, "Transport: paper and conservative").

The mapped vertical velocity W comes from continuity, the species equation is in divergence
form (the box scheme's control volumes with their own face velocities, box.conservative_species,
the default; or the Galerkin form with its x-term integrated by parts in the column rule,
forms.conservative_transport), and h follows from the volume flux. Then the volume, heavy and
mass fluxes are the same at EVERY node column to solver tolerance, and the far field is the
fully developed state of the inlet fluxes. The paper's model run alongside shows that these
checks can fail: it drifts by percents.

The fluxes are conserved to round-off on the box scheme (measured <= 8.9e-16 on 125 x 13):
asserted at 1e-13 relative; with the logit-Galerkin form to Newton's tolerance (its column rule
integrates the x-term by parts), asserted within 1.5x of the measured figure.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
from conftest import COARSE_FEM, solve_fem

from chutefem.case_model import build_model
from chutefem.fem.diagnostics import Columns, f_range, heights
from chutefem.fem.states import snapshot
from chutefem.loading import load_case
from chutefem.model.limits import fully_developed


def _solve(overrides):
    case = load_case(None, overrides)
    nw, report = solve_fem(case)
    return case, nw, report


def _drifts(nw) -> dict:
    c = Columns(nw.problem).integrals(nw.x)
    h = heights(nw.problem, nw.x)
    vol = h * c["U"]
    return {"mass": float(np.max(np.abs(c["q"] / c["q"][0] - 1.0))),
            "heavy": float(np.max(np.abs(c["q_H"] / c["q_H"][0] - 1.0))),
            "volume": float(np.max(np.abs(vol / vol[0] - 1.0)))}


@pytest.mark.parametrize("scene", ["coupled", "segregation"])
def test_every_flux_conserved_at_every_column(scene, figures):
    """FEM conservative transport on its box scheme, 125 x 13: the mass, heavy and volume fluxes at every column."""
    extra = ["scene=segregation"] if scene == "segregation" else []
    _, pb, _ = _solve(COARSE_FEM + extra + ["model.transport=conservative"])
    d = _drifts(pb)
    figures.roundoff("mass / heavy / volume flux at every column (relative)", [d["mass"], d["heavy"], d["volume"]])
    f_min, f_max = f_range(pb.problem, pb.x)
    assert f_min >= 0.0 and f_max <= 1.0, (f_min, f_max)


def test_paper_model_drifts_where_conservative_does_not(figures):
    """The paper's transport on the same mesh: only the imposed mass flux is conserved; heavy and volume fluxes
    drift."""
    _, pb, _ = _solve(COARSE_FEM)
    d = _drifts(pb)
    figures.roundoff("mass flux at every column (relative)", d["mass"])
    figures.pin("heavy / volume flux drift", [d["heavy"], d["volume"]])


# the logit-Galerkin form's column rule integrates the x-term by parts: its heavy flux over the far
# field's 40000 d drifts by Newton's tolerance, not round-off (measured 2.0e-13 at 250 x 50)
GALERKIN_HEAVY = 3e-13


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["box", "galerkin"])
def test_far_field_is_fully_developed_state_of_inlet_fluxes(scheme, figures):
    """FEM conservative far field, 31 deg, L = 40000, 250 x nxi: the fully developed state of the inlet fluxes.

    h and f(xi) at the outlet against limits.fully_developed(case), the binary state of the
    INLET Q and Q_H (exact for conservative transport): the defects, an error of the
    xi-discretisation alone (the same to 8 digits on 125 x nxi and 500 x nxi), at order 2."""
    res = {}
    for nxi in (25, 50):
        case, pb, _ = _solve(["chute.theta_deg=31", "chute.length=40000", "numerics.nx=250",
                              "numerics.newton_max_it=150", "model.transport=conservative", f"numerics.nxi={nxi}",
                              f"numerics.species_scheme={scheme}",
                              "numerics.surface_grading=1", "numerics.inlet_grading=1"])  # uniform, as pinned
        fd = fully_developed(build_model(case))
        h = heights(pb.problem, pb.x)
        snap = snapshot(pb.problem, pb.x)
        disc = pb.problem.disc
        f = disc.fraction_of(snap["comps"][disc.components.index(disc.species[0])][-1])
        f_fd = np.interp(snap["xi"] * fd.h_inf, fd.profiles["y"], fd.profiles["f"])
        res[nxi] = {"h_defect": float(h[-1] - fd.h_inf), "f_defect": float(np.max(np.abs(f - f_fd))),
                    "heavy_drift": _drifts(pb)["heavy"]}
    for nxi, r in res.items():
        figures.pin(f"h(L) - h_inf [d], nxi = {nxi}", r["h_defect"])
        figures.pin(f"max |f - f_inf| at L, nxi = {nxi}", r["f_defect"])
    drifts = [r["heavy_drift"] for r in res.values()]
    if scheme == "box":
        figures.roundoff("heavy flux at every column, nxi = 25, 50 (relative)", drifts)
    else:
        figures.below("heavy flux at every column, nxi = 25, 50 (relative; Newton)", drifts, GALERKIN_HEAVY)
    figures.order("orders 25-50 (h, f)", [np.log2(res[25][k] / res[50][k]) for k in ("h_defect", "f_defect")], 2.0)


def test_output_fields_read_the_conservative_components():
    """fields.py must split the unknown with its transport (the W field sits before h): the
    pressure it writes at the base is K phi h m(0) of the solution, and v_y = 0 on the base."""
    import ufl  # noqa: F401
    from dolfinx import fem

    from chutefem.fem import fields

    case, nw, _ = _solve(COARSE_FEM + ["model.transport=conservative"])
    pb = nw.problem
    ex = fields.expressions(pb)
    V = fem.functionspace(pb.mesh, ("Lagrange", 1))
    vals = {}
    for key in ("P", "v"):
        fn = fem.Function(V)
        fn.interpolate(fem.Expression(ex[key], V.element.interpolation_points))
        vals[key] = fn.x.array
    X = V.tabulate_dof_coordinates()
    base = np.flatnonzero(np.abs(X[:, 1]) < 1e-9)
    snap = snapshot(pb, nw.x)
    m0 = np.interp(X[base, 0], snap["x"], snap["comps"][pb.components.index("m")][:, 0])
    h = np.interp(X[base, 0], snap["x"], snap["h"])
    assert np.allclose(vals["P"][base], case.laws().pressure(h * m0), rtol=1e-10)
    assert np.max(np.abs(vals["v"][base])) < 1e-12
