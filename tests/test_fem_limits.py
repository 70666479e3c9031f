"""FEM solutions against the exact limits of the model (chutefem/model/limits.py) and its invariants.

(a) The flow scene reaches the Bagnold state far downstream (L = 10000).
(b) The coupled scene reaches the fully developed coupled state of the OUTLET
    heavy flux (the paper's model does not conserve the heavy flux, docs/model.md),
    in a chute long enough for segregation to saturate (theta = 31, L = 40000).
(c) The total mass flux is imposed at every column (flux_error at solver
    tolerance); f stays in [0, 1] for every shipped case file.

The far-field defects are discretisation errors of the cross-stream (xi)
direction: they are measured on two or three nxi and must fall at second order.
"""

from __future__ import annotations

import json

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
from conftest import CASES, COARSE_FEM, solve_fem
from mpi4py import MPI

from chutefem.case_model import build_model
from chutefem.fem.diagnostics import Columns, heights
from chutefem.fem.states import snapshot
from chutefem.loading import load_case
from chutefem.model.bagnold import bagnold_velocity
from chutefem.model.limits import fully_developed, mixture_state
from chutefem.runs.dispatch import quiet, run_case


def solve(path, overrides):
    case = load_case(path, overrides)
    nw, report = solve_fem(case)
    return case, nw, report


def outlet_profile(nw, comp: int):
    snap = snapshot(nw.problem, nw.x)
    return snap["xi"], snap["comps"][comp][-1], snap


def column_at(nw, frac: float) -> int:
    x = nw.problem.red.xcol
    return int(np.searchsorted(x, frac * x[-1]))


# -- (a) flow: Bagnold far field --------------------------------------------------

FLOW_LONG = ["chute.length=10000", "numerics.nx=250", "numerics.newton_max_it=80"]


# measured at commit 8f16d34: h(L) - h_inf at nxi = 25 / 50 / 100 (docs/verification.md); deterministic
# discretisation errors, pinned within 1 % (the printed figures' rounding and Newton's tolerance)
FLOW_DEFECTS = {25: 5.44e-4, 50: 1.426e-4, 100: 3.838e-5}
PIN = 0.01
# the imposed mass flux at every column: Newton's last residual (newton_rtol 1e-10) sets it, not
# round-off: measured 5.7e-14 .. 6.1e-13 on the CI-size cases below, 3.0e-12 on 125 x 100
FLUX_TOL = 1e-11


@pytest.mark.slow
def test_flow_reaches_bagnold_state_far_downstream(record_property):
    """L = 10000, 250 x nxi: outlet h - h_inf at the figures of FLOW_DEFECTS (orders 1.93, 1.89:
    theory 2 within 0.15); the outlet u is Bagnold's, v_avg = v_inf to 1e-4."""
    defects = {}
    for nxi in FLOW_DEFECTS:
        case, pb, report = solve(CASES / "flow.yaml", FLOW_LONG + [f"numerics.nxi={nxi}"])
        fd = fully_developed(build_model(case))
        h = heights(pb.problem, pb.x)
        defects[nxi] = float(h[-1] - fd.h_inf)
        # the outlet is in the far field (e-folding length ~ 720 d): flat over the last 10 %
        assert abs(h[column_at(pb, 0.9)] - h[-1]) < 2e-5
    record_property("h_outlet_minus_h_inf", defects)
    for nxi, stated in FLOW_DEFECTS.items():
        assert defects[nxi] == pytest.approx(stated, rel=PIN), (nxi, defects)
    orders = np.log2(defects[25] / defects[50]), np.log2(defects[50] / defects[100])
    record_property("orders", orders)
    assert all(abs(o - 2.0) <= 0.15 for o in orders), orders
    # the outlet velocity profile is Bagnold's
    xi, u, _ = outlet_profile(pb, 0)
    u_b = bagnold_velocity(xi * fd.h_inf, fd.h_inf, case.laws())
    record_property("u_outlet_max_error", float(np.max(np.abs(u - u_b))))
    assert np.max(np.abs(u - u_b)) < 2e-3 * u_b.max()
    cols = Columns(pb.problem).integrals(pb.x)
    assert abs(cols["U"][-1] - fd.v_inf) < 1e-4 * fd.v_inf


# -- (b) coupled: fully developed state of the outlet heavy flux --------------------

# uniform cells, as the pins were measured (the coupled scene's default grading would change them)
COUPLED_LONG = ["chute.theta_deg=31", "chute.length=40000", "numerics.nx=125", "numerics.newton_max_it=150",
                "numerics.surface_grading=1", "numerics.inlet_grading=1"]


def _coupled_far_field(nxi, scheme="box"):
    case, nw, report = solve(None, COUPLED_LONG + [f"numerics.nxi={nxi}", f"numerics.species_scheme={scheme}"])
    pb = nw.problem
    model = build_model(case)
    cols = Columns(pb).integrals(nw.x)
    Q = pb.flux(pb.r)
    far = mixture_state(model.laws, Q, [float(cols["q_H"][-1])])
    h = heights(pb, nw.x)
    xi, v, snap = outlet_profile(nw, 1)  # the species unknown: f (box) or g = logit f (galerkin)
    f_out = pb.disc.fraction_of(v)
    f_far = np.interp(xi * far.h_inf, far.profiles["y"], far.profiles["f"])
    # saturation: nothing changes over the last 20 % of the chute
    j = column_at(nw, 0.8)
    sat_h = abs(h[j] - h[-1])
    sat_f = float(np.max(np.abs(pb.disc.fraction_of(snap["comps"][1][j]) - f_out)))
    return {
        "h_defect": float(h[-1] - far.h_inf), "f_defect": float(np.max(np.abs(f_out - f_far))),
        "sat_h": float(sat_h), "sat_f": sat_f, "heavy_flux_drift": float(cols["q_H"][-1] / cols["q_H"][0] - 1.0),
        "h_inf_inlet_flux": fully_developed(model).h_inf, "h_outlet": float(h[-1]),
        "flux_error": float(np.max(np.abs(cols["q"] / Q - 1.0))),
    }


# Measured at commit 8f16d34 (docs/verification.md). The box scheme (the default) is being changed
# (issue #14): its figures are upper bounds (5 % above today's), its order theory; the logit
# Galerkin figures are pinned within 1 %.
BOX_FAR = {"h_defect": 4.2e-4, "f_defect": 6.4e-5}  # today 3.95e-4, 6.05e-5 at nxi = 100
LOGIT_FAR = {25: {"h_defect": 4.809e-3, "f_defect": 2.601e-3}, 50: {"h_defect": 1.2085e-3, "f_defect": 7.362e-4}}


@pytest.mark.slow
def test_coupled_reaches_fully_developed_state_of_outlet_heavy_flux(record_property):
    """theta = 31, L = 40000, 125 x 50 and 125 x 100, box scheme: h and f(xi) at the outlet against
    mixture_state(Q, Q_H,out) within BOX_FAR at nxi = 100, both defects at order 2 in nxi (within 0.15)."""
    res = {nxi: _coupled_far_field(nxi) for nxi in (50, 100)}
    record_property("far_field", res)
    r = res[100]
    assert r["sat_h"] < 1e-6 and r["sat_f"] < 1e-6, r  # saturated inside the domain
    assert abs(r["h_defect"]) <= BOX_FAR["h_defect"], r
    assert r["f_defect"] <= BOX_FAR["f_defect"], r
    assert r["flux_error"] <= FLUX_TOL, r
    # the defect is a discretisation error: second order in nxi
    orders = {k: float(np.log2(abs(res[50][k] / res[100][k]))) for k in ("h_defect", "f_defect")}
    record_property("orders", orders)
    assert all(abs(o - 2.0) <= 0.15 for o in orders.values()), orders
    # the paper's model does not conserve the heavy flux (docs/model.md: -8 % .. +16 %):
    # the far field is NOT the fully developed state of the inlet heavy flux
    assert 0.05 < r["heavy_flux_drift"] < 0.2, r
    assert abs(r["h_outlet"] - r["h_inf_inlet_flux"]) > 0.1, r


@pytest.mark.slow
def test_coupled_far_field_logit_galerkin(record_property):
    """The same far field with numerics.species_scheme = galerkin on 125 x 25 and 125 x 50 (nxi = 100
    costs 170 s of Newton iterations): the defects pinned at LOGIT_FAR within 1 %, h at order 2
    (1.99; f 1.82 here, 1.94 from 50 to 100, not asserted)."""
    res = {nxi: _coupled_far_field(nxi, "galerkin") for nxi in LOGIT_FAR}
    record_property("far_field", res)
    for nxi, stated in LOGIT_FAR.items():
        assert res[nxi]["sat_h"] < 1e-6 and res[nxi]["sat_f"] < 1e-6, res[nxi]
        for key, value in stated.items():
            assert res[nxi][key] == pytest.approx(value, rel=PIN), (nxi, key, res[nxi])
    order = float(np.log2(res[25]["h_defect"] / res[50]["h_defect"]))
    assert abs(order - 2.0) <= 0.15, order


# -- (c) mass flux at every column, bounds of f --------------------------------------

CASE_FILES = sorted(CASES.glob("*.yaml"))


@pytest.fixture(scope="module")
def case_runs(tmp_path_factory):
    """Every shipped case through the FEM run (summary.json, fields.npz), at its own resolution."""
    out = {}
    root = tmp_path_factory.mktemp("fem_cases")
    for path in CASE_FILES:
        case = load_case(path)
        target = run_case(case, "fem", root / path.stem, force=False, log=quiet, comm=MPI.COMM_WORLD)
        out[path.stem] = (json.loads((target / "summary.json").read_text()), np.load(target / "fields.npz"))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", [p.stem for p in CASE_FILES])
def test_f_in_unit_interval_every_case(case_runs, name, record_property):
    summary, fields = case_runs[name]
    assert summary["converged"]
    record_property("wall_time_s", summary["wall_time_s"])
    if summary["scene"] == "flow":
        assert summary["f_min"] is None and "f" not in fields.files
        return
    # every species' fraction (f_<name>; a binary's f is its heavy one)
    f = np.array([fields[k] for k in fields.files if k == "f" or k.startswith("f_")])
    assert np.isfinite(f).all() and len(f) >= 2
    assert -1e-6 <= summary["f_min"] and summary["f_max"] <= 1.0 + 1e-6
    assert -1e-6 <= f.min() and f.max() <= 1.0 + 1e-6
    record_property("f_range", (float(f.min()), float(f.max())))


@pytest.mark.slow
def test_mass_flux_every_column_default_case(case_runs):
    summary, _ = case_runs["default"]
    assert summary["flux_error"] <= FLUX_TOL, summary["flux_error"]
    assert summary["h_outlet"] != summary["h_inlet"]  # h really is free


@pytest.mark.parametrize("path,overrides", [
    (None, COARSE_FEM),
    (CASES / "flow.yaml", COARSE_FEM),
], ids=["default_125x13", "flow_125x13"])
def test_mass_flux_every_column_coarse(path, overrides):
    """The constraint itself, column by column (coupled and flow scenes)."""
    case, nw, _ = solve(path, overrides)
    q = Columns(nw.problem).integrals(nw.x)["q"]
    assert np.max(np.abs(q / nw.problem.flux(nw.problem.r) - 1.0)) <= FLUX_TOL


@pytest.mark.slow
def test_mass_flux_every_column_segregation_scene(case_runs):
    """The box scheme's backward Euler in x conserves the heavy flux at every node column of the
    segregation scene to round-off: the prescribed u is x-independent, so column i's species
    equations summed with the nodal rule in xi give sum_j w_j u_j (f_ij - f_i-1,j) = 0 (the
    fluxes across the layer telescope). Galerkin in x conserved it only in a weighted sense
    (flux_error ~1e-7, a strict xfail before; test_segregation_scene_flux_drift_... below)."""
    for name in ("segregation", "segregation_slip"):
        summary, _ = case_runs[name]
        assert summary["flux_error"] <= 1e-10, (name, summary["flux_error"])


def test_segregation_scene_flux_drift_is_a_discretisation_error(record_property):
    """With Galerkin in x (numerics.species_x: galerkin, kept for comparison) the segregation
    scene's mass-flux drift falls with nx at second order: it is the Galerkin-in-x error of the
    non-conservative transport term, not a leak."""
    errs = {}
    for nx in (250, 500, 1000):  # box scheme: 9.0e-8 at nx 125, pre-asymptotic (order 1.1 to 250)
        case, pb, _ = solve(CASES / "segregation.yaml", [f"numerics.nx={nx}", "numerics.species_x=galerkin",
                                                         "numerics.species_unknown=logit"])
        q = Columns(pb.problem).integrals(pb.x)["q"]
        errs[nx] = float(np.max(np.abs(q / q[0] - 1.0)))
    record_property("flux_error_vs_nx", errs)
    assert errs[250] < 1e-6
    orders = [np.log2(errs[250] / errs[500]), np.log2(errs[500] / errs[1000])]
    record_property("orders", orders)
    assert all(abs(o - 2.0) <= 0.15 for o in orders), (errs, orders)  # measured 2.00, 2.00


def test_mass_flux_every_column_table_inlet():
    case, nw, _ = solve(CASES / "coupled_table_inlet.yaml", [])
    q = Columns(nw.problem).integrals(nw.x)["q"]
    err = np.abs(q / nw.problem.flux(nw.problem.r) - 1.0)
    assert np.max(err[1:]) <= FLUX_TOL  # downstream of the inlet
    assert err[0] <= FLUX_TOL, err[0]
