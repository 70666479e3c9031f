"""FEM solutions against the exact limits of the model (chutefem/model/limits.py) and its invariants.

(a) The flow scene reaches the Bagnold state far downstream (L = 10000).
(b) The coupled scene reaches the fully developed coupled state of the OUTLET
    heavy flux (the paper's model does not conserve the heavy flux, docs/model.md),
    in a chute long enough for segregation to saturate (theta = 31, L = 40000).
(c) The total mass flux is imposed at every column, to round-off (measured
    <= 2.3e-15: Newton's last step leaves the linear constraint row at round-off);
    f stays in [0, 1] for every shipped case file.

The far-field defects are discretisation errors of the cross-stream (xi)
direction: pinned at the figures of docs/results/verification_exact.md within 1 %
and falling at second order.
"""

from __future__ import annotations

import json

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
from conftest import CASES, COARSE_FEM, solve_fem
from figures import ROUNDOFF
from mpi4py import MPI

from chutefem.case_model import build_model
from chutefem.fem.diagnostics import Columns, heights
from chutefem.fem.states import snapshot
from chutefem.loading import load_case
from chutefem.model.bagnold import bagnold_velocity
from chutefem.model.limits import fully_developed, mixture_state
from chutefem.runs import crosscheck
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


@pytest.mark.slow
def test_flow_reaches_bagnold_state_far_downstream(figures):
    """FEM flow far field, L = 10000, 250 x nxi: h(L) - h_inf at second order in nxi.

    The outlet u is Bagnold's and v_avg is v_inf, to the discretisation error (pinned)."""
    defects = {}
    for nxi in (25, 50, 100):
        case, pb, report = solve(CASES / "flow.yaml", FLOW_LONG + [f"numerics.nxi={nxi}"])
        fd = fully_developed(build_model(case))
        h = heights(pb.problem, pb.x)
        defects[nxi] = float(h[-1] - fd.h_inf)
    for nxi, d in defects.items():
        figures.pin(f"h(L) - h_inf, nxi = {nxi}", d)
    figures.order("order in nxi, 25-50-100", [np.log2(defects[25] / defects[50]), np.log2(defects[50] / defects[100])],
                  2.0)
    # the outlet is in the far field (e-folding length ~ 720 d): flat over the last 10 %
    figures.below("|h(0.9 L) - h(L)| [d], nxi = 100", abs(h[column_at(pb, 0.9)] - h[-1]), 1.1e-5)
    xi, u, _ = outlet_profile(pb, 0)
    u_b = bagnold_velocity(xi * fd.h_inf, fd.h_inf, case.laws())
    figures.pin("max |u - u_Bagnold| / max u_Bagnold at L, nxi = 100", np.max(np.abs(u - u_b)) / u_b.max())
    figures.pin("v_avg(L) / v_inf - 1, nxi = 100", Columns(pb.problem).integrals(pb.x)["U"][-1] / fd.v_inf - 1.0)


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
        "sat": max(float(sat_h), sat_f), "heavy_flux_drift": float(cols["q_H"][-1] / cols["q_H"][0] - 1.0),
        "h_inf_inlet_flux": fully_developed(model).h_inf, "h_outlet": float(h[-1]),
        "flux_error": float(np.max(np.abs(cols["q"] / Q - 1.0))),
    }


def _far_field_figures(figures, res: dict, saturated: float) -> None:
    """The defects of every level pinned; saturated inside the domain (to within ``saturated``)."""
    levels = sorted(res)
    for nxi in levels:
        figures.pin(f"h(L) - h_inf [d], nxi = {nxi}", res[nxi]["h_defect"])
        figures.pin(f"max |f - f_inf| at L, nxi = {nxi}", res[nxi]["f_defect"])
    figures.below("saturation: max |h, f (0.8 L) - (L)|", [r["sat"] for r in res.values()], saturated)


@pytest.mark.slow
def test_coupled_reaches_fully_developed_state_of_outlet_heavy_flux(figures):
    """FEM coupled far field, 31 deg, L = 40000, 125 x nxi, box scheme: the fully developed state of the outlet heavy
    flux.

    The paper's model does not conserve the heavy flux (docs/model.md), so the far field is
    not the state of the inlet fluxes: its drift and the gap in h are pinned too."""
    res = {nxi: _coupled_far_field(nxi) for nxi in (50, 100)}
    _far_field_figures(figures, res, 4.5e-7)  # measured 3.1e-7, 2.8e-7
    figures.order("order in nxi of h, f, 50-100",
                  [np.log2(abs(res[50][k] / res[100][k])) for k in ("h_defect", "f_defect")], 2.0)
    r = res[100]
    figures.roundoff("mass flux at every column, nxi = 50, 100 (relative)", [res[n]["flux_error"] for n in res])
    figures.pin("heavy-flux drift q_H(L) / q_H(0) - 1, nxi = 100", r["heavy_flux_drift"])
    figures.pin("h(L) - h_inf of the inlet fluxes [d], nxi = 100", r["h_outlet"] - r["h_inf_inlet_flux"])


@pytest.mark.slow
def test_coupled_far_field_logit_galerkin(figures):
    """The same far field, numerics.species_scheme = galerkin, 125 x 25 and 125 x 50.

    nxi = 100 costs 170 s of Newton iterations; h at order 2, f (1.82 here, 1.94 from 50 to
    100) not asserted."""
    res = {nxi: _coupled_far_field(nxi, "galerkin") for nxi in (25, 50)}
    _far_field_figures(figures, res, 9e-8)  # measured 5.4e-8, 6.1e-8
    figures.order("order in nxi of h, 25-50", np.log2(res[25]["h_defect"] / res[50]["h_defect"]), 2.0)
    figures.note("order in nxi of f, 25-50", np.log2(res[25]["f_defect"] / res[50]["f_defect"]),
                 "pre-asymptotic on these meshes")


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
def test_f_in_unit_interval_every_case(case_runs, name, figures):
    """Every shipped case converges with the FEM, f in [0, 1] to round-off."""
    summary, fields = case_runs[name]
    assert summary["converged"]
    if summary["scene"] == "flow":
        assert summary["f_min"] is None and "f" not in fields.files
        return
    # every species' fraction (f_<name>; a binary's f is its heavy one)
    f = np.array([fields[k] for k in fields.files if k == "f" or k.startswith("f_")])
    assert np.isfinite(f).all() and len(f) >= 2
    figures.within("f_min, f_max", [f.min(), f.max()], -ROUNDOFF, 1.0 + ROUNDOFF, "in [0, 1] to 1e-13")


@pytest.mark.slow
def test_mass_flux_every_column_default_case(case_runs, figures):
    """The default case: the mass flux at every column; h is free."""
    summary, _ = case_runs["default"]
    figures.roundoff("mass flux at every column (relative)", summary["flux_error"])
    assert summary["h_outlet"] != summary["h_inlet"]  # h really is free


@pytest.mark.slow
def test_the_default_case_is_in_the_paper_class_and_within_its_bounds(case_runs, figures):
    """The default case's built-in cross-check: the paper resolution class, its differences within the class's bounds.

    The default 125 x 50 graded 10/10 is the finest class of runs/crosscheck.py (nxi >= 50,
    surface_grading >= 10): the only run of that class in the suite. Its differences from the
    marching solution on the same cells are discretisation differences (pinned) and lie within
    the class's documented bounds (test_crosscheck.py holds the bounds against the page)."""
    d = case_runs["default"][0]["marching_difference"]
    assert d["resolution_class"] == crosscheck.CLASSES[0].name and d["within_bounds"] is True, d
    for key in crosscheck.CHECKED:
        figures.pin(f"{key} FEM - marching (max over 0.1 L .. L)", d["differences"][key])
        assert d["differences"][key] <= d["bounds"][key]


@pytest.mark.parametrize("path,overrides", [
    (None, COARSE_FEM),
    (CASES / "flow.yaml", COARSE_FEM),
], ids=["default_125x13", "flow_125x13"])
def test_mass_flux_every_column_coarse(path, overrides, figures):
    """The constraint itself, column by column (coupled and flow scenes)."""
    case, nw, _ = solve(path, overrides)
    q = Columns(nw.problem).integrals(nw.x)["q"]
    figures.roundoff("mass flux at every column (relative)", np.max(np.abs(q / nw.problem.flux(nw.problem.r) - 1.0)))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["segregation", "segregation_slip"])
def test_mass_flux_every_column_segregation_scene(case_runs, name, figures):
    """The segregation scene's box scheme conserves the mass flux at every node column to round-off.

    The prescribed u is x-independent, so column i's species equations summed with the nodal
    rule in xi give sum_j w_j u_j (f_ij - f_i-1,j) = 0: the fluxes across the layer telescope."""
    summary, _ = case_runs[name]
    figures.roundoff("mass flux at every column (relative)", summary["flux_error"])


@pytest.mark.slow
def test_segregation_scene_box_flux_is_exact_at_every_nx(figures):
    """The same at nx = 250, 500 and 1000: round-off, not a discretisation error falling with nx."""
    errs = []
    for nx in (250, 500, 1000):
        case, nw, _ = solve(CASES / "segregation.yaml", [f"numerics.nx={nx}"])
        assert case.species_scheme == "box" and case.numerics.species_x == "euler"
        q = Columns(nw.problem).integrals(nw.x)["q"]
        errs.append(float(np.max(np.abs(q / q[0] - 1.0))))
    figures.roundoff("mass flux at every column, nx = 250 / 500 / 1000", errs)


def test_segregation_scene_flux_drift_is_a_discretisation_error(figures):
    """With Galerkin in x (numerics.species_x: galerkin) the segregation scene's flux drift falls at second order in nx.

    It is the Galerkin-in-x error of the non-conservative transport term, not a leak: a
    weighted, not a nodal, conservation."""
    errs = {}
    for nx in (250, 500, 1000):
        case, pb, _ = solve(CASES / "segregation.yaml", [f"numerics.nx={nx}", "numerics.species_x=galerkin",
                                                         "numerics.species_unknown=logit"])
        q = Columns(pb.problem).integrals(pb.x)["q"]
        errs[nx] = float(np.max(np.abs(q / q[0] - 1.0)))
    figures.pin("mass-flux drift, nx = 250 / 500 / 1000", list(errs.values()))
    figures.order("order in nx", [np.log2(errs[250] / errs[500]), np.log2(errs[500] / errs[1000])], 2.0)


def test_mass_flux_every_column_table_inlet(figures):
    """The tabulated inlet (coupled_table_inlet.yaml): the mass flux at every column, the inlet's included."""
    case, nw, _ = solve(CASES / "coupled_table_inlet.yaml", [])
    q = Columns(nw.problem).integrals(nw.x)["q"]
    figures.roundoff("mass flux at every column (relative)", np.max(np.abs(q / nw.problem.flux(nw.problem.r) - 1.0)))
