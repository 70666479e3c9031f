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
# every flux at every station: the per-station Newton tolerance, accumulated along x, sets the drift
# (measured on the default case: volume 7.5e-12, mass 6.7e-11, heavy 2.0e-10); 1e-9 asserted
FLUX_TOL = 1e-9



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


def test_default_case_conserves_volume_mass_and_heavy_flux_at_every_station(tmp_path):
    """Default case (coupled r = 2, 25 deg, L = 1000, nxi = 25): every flux within FLUX_TOL (the
    paper's model: heavy flux drifts by 3.5 %, volume flux by 1.8 %)."""
    case = load_case(None, [CONS])
    out = run_case(case, "marching", tmp_path / "run", False, quiet)
    s = json.loads((out / "summary.json").read_text())
    assert s["transport"] == "conservative" and s["converged"]
    assert max(s["species_flux_drift"], s["flux_error"], s["volume_flux_error"]) <= FLUX_TOL, s
    assert 0.0 <= s["f_min"] and s["f_max"] <= 1.0
    # the same from the profiles of every station, in the solver's quadrature
    pb, res, c = march_profiles(case)
    laws = case.laws()
    qV = c.h * c.v_avg
    for q in (qV, c.q, c.q_H):
        assert np.abs(q / q[0] - 1).max() <= FLUX_TOL
    # mass = phi (volume + (r - 1) heavy volume): conserved because both parts are
    assert np.abs(c.q - (laws.phi * qV + (laws.r - 1) / laws.r * c.q_H)).max() < 1e-12 * c.q[0]
    F = pb.column.split(res.z)[0]["f"]
    assert F.min() >= 0.0 and F.max() <= 1.0
    # W at the surface is -d(Q_V)/dx: zero to the Newton tolerance at every station
    w = pb.column.split(res.z)[0]["w"]
    assert np.abs(w[1:, -1]).max() < 1e-8 * np.abs(w[1:]).max()
    # and the paper's model on the same case does drift (what this variant removes)
    cp = march_profiles(load_case(None, []))[2]
    assert np.abs(cp.q_H / cp.q_H[0] - 1).max() > 1e-2


def test_flow_scene_conserves_and_tends_to_bagnold_state():
    """Monodisperse 29 deg, L = 20000, nxi = 50: h(L) / h_inf - 1 measured 1e-6 (paper form: < 1e-4 asserted)."""
    case = load_case(None, ["scene=flow", "chute.length=20000", "numerics.nxi=50", "chute.theta_deg=29", CONS])
    c = march_profiles(case)[2]
    assert np.abs(c.h * c.v_avg / (c.h[0] * c.v_avg[0]) - 1).max() <= FLUX_TOL
    h_inf = fully_developed(build_model(case)).h_inf
    assert abs(c.h[-1] / h_inf - 1) < 1e-4


def test_segregation_scene_paper_and_conservative_forms_coincide():
    """Prescribed x-independent flow: W = 0 and d(h u f)/dx = h u f_x, so the two forms agree to round-off."""
    zs = []
    for t in ("paper", "conservative"):
        case = load_case(None, ["scene=segregation", f"model.transport={t}"])
        pb, res, c = march_profiles(case)
        assert np.abs(c.q_H / c.q_H[0] - 1).max() < 1e-11
        zs.append(res.z)
    assert zs[0].shape == zs[1].shape
    assert np.abs(zs[0] - zs[1]).max() < 1e-12


# relative h and Delta y_com defects and max |f - f_inf| at x = L, measured at commit 8f16d34
FAR_FIELD = {25: [-4.209e-4, -1.700e-3, 2.661e-3], 50: [-1.030e-4, -4.201e-4, 6.382e-4]}


def test_far_field_is_fully_developed_state_of_inlet_fluxes():
    """Default case on a long chute (L = 10^5 ~ 3.5 L_seg), cells graded 10:1, nxi = 25 and 50,
    against chutefem.model.limits.fully_developed (inlet Q, Q_H): h / h_inf - 1, Delta y_com /
    Delta y_com,inf - 1 and max |f - f_inf| at FAR_FIELD within 1 % (the remaining approach to the
    limit at x = L is ~1e-5, below both), at order 2 in nxi within 0.15 (2.03, 2.02, 2.06)."""
    errs = {}
    for n in FAR_FIELD:
        case = load_case(None, ["chute.length=100000", f"numerics.nxi={n}", "numerics.surface_grading=10", CONS])
        pb, res, c = march_profiles(case)
        assert np.abs(c.q_H / c.q_H[0] - 1).max() <= FLUX_TOL
        fd = fully_developed(build_model(case))
        f = pb.column.split(res.z[-1])[0]["f"]
        f_exact = np.interp(pb.column.grid.xi, fd.profiles["xi"], fd.profiles["f"])
        errs[n] = np.array([c.h[-1] / fd.h_inf - 1, c.dycom[-1] / fd.dycom_inf - 1, np.abs(f - f_exact).max()])
    for n, stated in FAR_FIELD.items():
        assert errs[n] == pytest.approx(np.array(stated), rel=0.01), errs
    orders = np.log2(errs[25] / errs[50])
    assert np.all(np.abs(orders - 2.0) <= 0.15), orders


def test_order_in_nxi_coupled_conservative_graded():
    """L = 500, cells graded 10:1, N = 25 .. 200: successive differences of h(L) and Delta y_com(L),
    every successive order at 2 within 0.15 (measured h 2.03, 2.01; Delta y_com 2.08, 2.03)."""
    case = load_case(None, ["chute.length=500", "numerics.surface_grading=10", CONS])
    runs = (march_profiles(case, n=n, rtol=1e-8)[2] for n in (25, 50, 100, 200))
    vals = np.array([[c.h[-1], c.dycom[-1]] for c in runs])
    d = np.abs(np.diff(vals, axis=0))
    orders = np.log2(d[:-1] / d[1:])
    assert np.all(np.abs(orders - 2.0) <= 0.15), orders


def test_order_in_dx_from_a_developed_station():
    """BDF2 in x, fixed steps 4, 2, 1 against 1/8, coupled, Bagnold-shaped inlet, started at
    x0 = 20 from an accurate adaptive solution to x = 120. Measured 2.01-2.02 in h, v_avg and
    Delta y_com (2.00 with nxi = 50 and steps down to 1/2 against 1/32).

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
    assert np.all(np.abs(orders - 2.0) < 0.15), orders


def test_baseline_refuses_conservative_transport(tmp_path):
    case = load_case(None, ["chute.length=5", CONS])
    with pytest.raises(InputError, match="transport"):
        run_case(case, "baseline", tmp_path / "p", False, quiet)
