"""Marching solver, ``model.transport = conservative`` (docs/model.md, mass-consistent variant).

Every test can fail: conservation is asserted at every station, the far field
against the exact fully developed state of the inlet fluxes (chutefem.model.limits),
orders from log2 of error ratios, the Jacobian against central differences.
Tolerances are set from the errors measured at the resolution used (given in
each docstring), not loosened to pass.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import central_difference_jacobian, march_profiles

from chutefem.case_model import build_model
from chutefem.errors import InputError
from chutefem.loading import load_case
from chutefem.marching.jacobian import ColouredJacobian
from chutefem.marching.problem import build_problem
from chutefem.marching.solve import column_profiles, march
from chutefem.marching.stepper import Marcher, MarchSettings
from chutefem.model.limits import fully_developed
from chutefem.runs.dispatch import quiet, run_case

CONS = "model.transport=conservative"


# the per-station Newton tolerance, accumulated along x, sets these: bounds within 1.5x of the figures measured
# (default case: volume 9.8e-13, mass 2.5e-12, heavy 7.6e-12; W(1) 1.9e-11 of max |W|; the flow scene's
# volume flux 8.2e-12; the far field's heavy flux 1.40e-10 / 1.26e-10 at nxi 25 / 50)
DEFAULT_FLUXES = {"volume": 1.4e-12, "mass": 3.8e-12, "heavy": 1.1e-11}
W_SURFACE = 2.8e-11
FLOW_VOLUME = 1.2e-11
FAR_HEAVY = {25: 2e-10, 50: 1.8e-10}



@pytest.mark.parametrize("scene", ["coupled", "flow", "segregation"])
def test_coloured_jacobian_with_vertical_velocity_matches_finite_differences(scene):
    """W couples every cell below in continuity; as an auxiliary unknown the pattern stays banded."""
    case = load_case(None, [f"scene={scene}", "numerics.nxi=12", "numerics.surface_grading=3", CONS])
    pb = build_problem(case)
    col = pb.column
    rng = np.random.default_rng(1)
    z = pb.z0 * (1 + 0.01 * rng.standard_normal(pb.z0.size))
    if "w" in col.names:
        col.split(z)[0]["w"][:] = 0.1 * rng.standard_normal(col.grid.n)  # a view: sets W in z
    a0 = 0.7
    hist = -a0 * col.transported(pb.z0 * (1 + 0.02 * rng.standard_normal(pb.z0.size)))
    J, R = ColouredJacobian(col)(z, a0, hist)
    assert np.allclose(R, col.residual(z, a0, hist), rtol=1e-13, atol=1e-15)
    Jfd = central_difference_jacobian(col, z, a0, hist)
    assert np.abs(J.toarray() - Jfd).max() <= 1e-7 * np.abs(Jfd).max()


def test_default_case_conserves_volume_mass_and_heavy_flux_at_every_station(tmp_path, figures):
    """Marching conservative transport, default case (nxi = 25): the volume, mass and heavy fluxes at every station.

    The per-station Newton tolerance, accumulated along x, sets them; the paper's model on the
    same case drifts by percents (what the conservative transport removes)."""
    case = load_case(None, [CONS])
    out = run_case(case, "marching", tmp_path / "run", False, quiet)
    s = json.loads((out / "summary.json").read_text())
    assert s["transport"] == "conservative" and s["converged"]
    assert 0.0 <= s["f_min"] and s["f_max"] <= 1.0
    # from the profiles of every station, in the solver's quadrature (summary.json says the same)
    pb, res, c = march_profiles(case)
    laws = case.laws()
    qV = c.h * c.v_avg
    drifts = [float(np.abs(q / q[0] - 1).max()) for q in (qV, c.q, c.q_H)]
    assert drifts == pytest.approx([s["volume_flux_error"], s["flux_error"], s["species_flux_drift"]], rel=1e-6)
    for (name, limit), d in zip(DEFAULT_FLUXES.items(), drifts):
        figures.below(f"{name} flux at every station (relative; Newton)", d, limit)
    # mass = phi (volume + (r - 1) heavy volume): conserved because both parts are
    figures.roundoff("mass - phi (volume + (r - 1)/r heavy) (relative)",
                     np.abs(c.q - (laws.phi * qV + (laws.r - 1) / laws.r * c.q_H)).max() / c.q[0])
    F = pb.column.split(res.z)[0]["f"]
    assert F.min() >= 0.0 and F.max() <= 1.0
    # W at the surface is -d(Q_V)/dx: zero to the Newton tolerance at every station
    w = pb.column.split(res.z)[0]["w"]
    figures.below("max |W(1)| / max |W| (Newton)", np.abs(w[1:, -1]).max() / np.abs(w[1:]).max(), W_SURFACE)
    cp = march_profiles(load_case(None, []))[2]
    figures.pin("the paper's transport: heavy-flux drift", np.abs(cp.q_H / cp.q_H[0] - 1).max())


def test_flow_scene_conserves_and_tends_to_bagnold_state(figures):
    """Marching conservative flow scene, 29 deg, L = 20000, nxi = 50: the volume flux, and the Bagnold far field."""
    case = load_case(None, ["scene=flow", "chute.length=20000", "numerics.nxi=50", "chute.theta_deg=29", CONS])
    c = march_profiles(case)[2]
    figures.below("volume flux at every station (relative; Newton)",
                  np.abs(c.h * c.v_avg / (c.h[0] * c.v_avg[0]) - 1).max(), FLOW_VOLUME)
    h_inf = fully_developed(build_model(case)).h_inf
    figures.pin("h(L) / h_inf - 1", c.h[-1] / h_inf - 1)


def test_segregation_scene_paper_and_conservative_forms_coincide(figures):
    """Marching segregation scene: the paper and conservative forms coincide (W = 0, d(h u f)/dx = h u f_x)."""
    zs, drifts = [], []
    for t in ("paper", "conservative"):
        case = load_case(None, ["scene=segregation", f"model.transport={t}"])
        pb, res, c = march_profiles(case)
        drifts.append(np.abs(c.q_H / c.q_H[0] - 1).max())
        zs.append(res.z)
    figures.roundoff("heavy flux at every station, paper / conservative (relative)", drifts)
    assert zs[0].shape == zs[1].shape
    figures.roundoff("max difference of the two states", np.abs(zs[0] - zs[1]).max(), asserted="≤ 1e-13 (round-off)")


def test_far_field_is_fully_developed_state_of_inlet_fluxes(figures):
    """Marching conservative far field, 25 deg, L = 1e5, graded 10: the fully developed state of the inlet fluxes.

    h / h_inf - 1, Delta y_com / Delta y_com,inf - 1 and max |f - f_inf| at x = L (the remaining
    approach to the limit there is ~1e-5, below all three) at order 2 in nxi."""
    errs = {}
    for n in (25, 50):
        case = load_case(None, ["chute.length=100000", f"numerics.nxi={n}", "numerics.surface_grading=10", CONS])
        pb, res, c = march_profiles(case)
        fd = fully_developed(build_model(case))
        f = pb.column.split(res.z[-1])[0]["f"]
        f_exact = np.interp(pb.column.grid.xi, fd.profiles["xi"], fd.profiles["f"])
        errs[n] = np.array([c.h[-1] / fd.h_inf - 1, c.dycom[-1] / fd.dycom_inf - 1, np.abs(f - f_exact).max()])
        figures.pin(f"h / h_inf - 1, Delta y_com / Delta y_com_inf - 1, max |f - f_inf|; nxi = {n}", errs[n])
        figures.below(f"heavy flux at every station, nxi = {n} (relative; Newton)",
                      np.abs(c.q_H / c.q_H[0] - 1).max(), FAR_HEAVY[n])
    figures.order("orders 25-50 (h, Delta y_com, f)", np.log2(errs[25] / errs[50]), 2.0)


def test_order_in_nxi_coupled_conservative_graded(figures):
    """Marching conservative, order in nxi, L = 500, graded 10, N = 25 .. 200: h(L) and Delta y_com(L)."""
    case = load_case(None, ["chute.length=500", "numerics.surface_grading=10", CONS])
    runs = (march_profiles(case, n=n, rtol=1e-8)[2] for n in (25, 50, 100, 200))
    vals = np.array([[c.h[-1], c.dycom[-1]] for c in runs])
    d = np.abs(np.diff(vals, axis=0))
    orders = np.log2(d[:-1] / d[1:])
    figures.order("h(L) orders 25-50-100-200", orders[:, 0], 2.0)
    figures.order("Delta y_com(L) orders 25-50-100-200", orders[:, 1], 2.0)


def test_order_in_dx_from_a_developed_station(figures):
    """Marching conservative, order in dx from a developed station: BDF2, fixed steps 4, 2, 1 against 1/8.

    Coupled, Bagnold-shaped inlet, started at x0 = 20 from an accurate adaptive solution to
    x = 120 (2.00 with nxi = 50 and steps down to 1/2 against 1/32).

    (Started at x = 0, fixed steps >= 1/64 do not resolve the inlet layer, x-scale
    ~1e-3 d, where |W| reaches ~10: that leaves an error ~1e-8 h that fixed steps
    do not reduce, so the observed order from x = 0 drops below 2 at small dx.
    Adaptive steps start at 1e-4 and resolve it.)
    """
    case = load_case(None, ["chute.length=20", "inlet.velocity.profile=bagnold", "numerics.nxi=20",
                            "numerics.surface_grading=10", CONS])
    pb, res = march(case, log=quiet, rtol=1e-10)
    col = pb.column

    def outlet(dx):
        r = Marcher(col, res.z[-1], 100.0, MarchSettings(dx=dx, rtol=1e-6, newton_tol=1e-13, newton_max_it=50)).run()
        c = column_profiles(col, r.x, r.z)
        return np.array([c.h[-1], c.v_avg[-1], c.dycom[-1]])

    ref = outlet(0.125)
    errs = np.array([np.abs(outlet(dx) - ref) for dx in (4.0, 2.0, 1.0)])
    orders = np.log2(errs[:-1] / errs[1:])
    figures.order("h(L), v_avg(L), Delta y_com(L): orders 4-2-1", orders.T.ravel(), 2.0)


def test_baseline_refuses_conservative_transport(tmp_path):
    case = load_case(None, ["chute.length=5", CONS])
    with pytest.raises(InputError, match="transport"):
        run_case(case, "baseline", tmp_path / "p", False, quiet)
