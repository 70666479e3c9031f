"""model.transport = conservative in the FEM (docs/model.md, "Transport: paper and conservative").

The mapped vertical velocity W comes from continuity, the species equation is in divergence
form (the box scheme's control volumes with their own face velocities, box.conservative_species,
the default; or the Galerkin form with its x-term integrated by parts in the column rule,
forms.conservative_transport), and h follows from the volume flux. Then the volume, heavy and
mass fluxes are the same at EVERY node column to solver tolerance, and the far field is the
fully developed state of the inlet fluxes. The paper's model run alongside shows that these
checks can fail: it drifts by percents.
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

# every flux at every column: Newton's last residual (newton_rtol 1e-10) sets the drift, not round-off
# (measured <= 4.2e-13 on 125 x 13, 4.8e-13 on the far-field mesh 250 x 50); 1e-11 asserted
FLUX_TOL = 1e-11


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
def test_every_flux_conserved_at_every_column(scene, record_property):
    extra = ["scene=segregation"] if scene == "segregation" else []
    _, pb, _ = _solve(COARSE_FEM + extra + ["model.transport=conservative"])
    d = _drifts(pb)
    record_property("drifts", d)
    assert d["mass"] <= FLUX_TOL and d["heavy"] <= FLUX_TOL and d["volume"] <= FLUX_TOL, d
    f_min, f_max = f_range(pb.problem, pb.x)
    assert f_min >= 0.0 and f_max <= 1.0, (f_min, f_max)


def test_paper_model_drifts_where_conservative_does_not(record_property):
    """The same mesh with the paper's transport: only the imposed mass flux is conserved."""
    _, pb, _ = _solve(COARSE_FEM)
    d = _drifts(pb)
    record_property("paper_drifts", d)
    assert d["mass"] <= FLUX_TOL
    assert d["heavy"] > 1e-3 and d["volume"] > 1e-3, d  # measured 3.5e-2, 1.7e-2


# h(L) - h_inf and max |f - f_inf| at the outlet (an error of the xi-discretisation alone: the
# galerkin ones the same to 8 digits on 125 x nxi and 500 x nxi, measured at commit 8f16d34), pinned
# within 1 %. The box scheme (the default since issue 14) has the smaller defects.
FAR_FIELD = {"galerkin": {25: {"h_defect": 5.529e-3, "f_defect": 1.475e-3},
                          50: {"h_defect": 1.392e-3, "f_defect": 3.891e-4}},
             "box": {25: {"h_defect": 4.069e-3, "f_defect": 3.995e-4},
                     50: {"h_defect": 1.026e-3, "f_defect": 1.017e-4}}}


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["box", "galerkin"])
def test_far_field_is_fully_developed_state_of_inlet_fluxes(scheme, record_property):
    """theta = 31, L = 40000, 250 x 25 and 250 x 50: h and f(xi) at the outlet against
    limits.fully_developed(case), the binary state of the INLET Q and Q_H (exact for conservative
    transport): the defects at FAR_FIELD within 1 %, both at order 2 in nxi within 0.15 (box 1.99,
    1.97; galerkin 1.99, 1.92)."""
    res = {}
    for nxi in FAR_FIELD[scheme]:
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
    record_property("far_field", res)
    assert res[50]["heavy_drift"] <= FLUX_TOL, res
    for nxi, stated in FAR_FIELD[scheme].items():
        for key, value in stated.items():
            assert res[nxi][key] == pytest.approx(value, rel=0.01), (nxi, key, res)
    orders = {k: float(np.log2(res[25][k] / res[50][k])) for k in ("h_defect", "f_defect")}
    record_property("orders", orders)
    assert all(abs(o - 2.0) <= 0.15 for o in orders.values()), orders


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
