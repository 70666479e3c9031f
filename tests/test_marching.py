"""Verification of the marching solver (chutefem.marching): orders, limits, invariants, outputs.

Every test can fail: rates are asserted from log2 of error ratios, limits
against the exact fully developed states of chutefem.model.limits.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import central_difference_jacobian, march_profiles

from chutefem.case_model import build_model
from chutefem.errors import SolverError
from chutefem.loading import load_case
from chutefem.marching.jacobian import ColouredJacobian
from chutefem.marching.problem import build_problem
from chutefem.marching.solve import march
from chutefem.model.closures import bernoulli, pair_flux
from chutefem.model.limits import fully_developed, mixture_state, segregation_limit
from chutefem.runs.dispatch import quiet, run_case


def successive_orders(values):
    """Orders log2(d_k / d_{k+1}) of the successive differences d_k = |v_{k+1} - v_k| of a ladder that
    halves the cell size (rows: levels; columns: quantities)."""
    d = np.abs(np.diff(np.asarray(values), axis=0))
    return np.log2(d[:-1] / d[1:])


def fitted_order(values):
    """Least-squares order of a ladder: minus the slope of log2 d_k against the level."""
    d = np.log2(np.abs(np.diff(np.asarray(values), axis=0)))
    return -np.polyfit(np.arange(d.shape[0]), d, 1)[0]



# -- building blocks -------------------------------------------------------------

@pytest.mark.parametrize("scene", ["coupled", "flow", "segregation"])
def test_coloured_complex_step_jacobian_matches_finite_differences(scene):
    case = load_case(None, [f"scene={scene}", "numerics.nxi=9", "numerics.surface_grading=3"])
    pb = build_problem(case)
    col = pb.column
    rng = np.random.default_rng(1)
    z = pb.z0 * (1 + 0.01 * rng.standard_normal(pb.z0.size))
    a0, hist = 0.7, -0.7 * col.transported(pb.z0)
    jac = ColouredJacobian(col)
    J, R = jac(z, a0, hist)
    Jfd = central_difference_jacobian(col, z, a0, hist)
    assert np.abs(J.toarray() - Jfd).max() <= 1e-7 * np.abs(Jfd).max()
    # the matrix from its pattern's CSC arrays is the COO -> CSC conversion's of the same values, bit for bit
    perm = jac.csc[0]
    values = np.empty_like(J.data)
    values[perm] = J.data  # back in the pattern's (rows, cols) order
    J_coo = sp.csc_matrix((values, (jac.rows, jac.cols)), shape=J.shape)
    assert all(np.array_equal(getattr(J, k), getattr(J_coo, k)) for k in ("indptr", "indices", "data"))


def test_species_flux_detailed_balance_and_bounds():
    Pe = np.array([0.0, 0.3, 3.0, 40.0])
    f_lo = np.array([0.3, 0.6, 0.9, 0.99])
    g_hi = np.log(f_lo / (1 - f_lo)) - Pe  # the discrete equilibrium logit f_{j+1} = logit f_j - Pe
    f_hi = 1 / (1 + np.exp(-g_hi))
    binary = lambda lo, hi: pair_flux(lo, hi, 1.0 - lo, 1.0 - hi, 1.0, Pe)  # heavy against light
    assert np.abs(binary(f_lo, f_hi)).max() < 1e-14
    # an empty donor cannot give: no heavy leaves a cell with f = 0, none enters one with f = 1
    assert (binary(np.zeros(4), f_hi) <= 0).all()
    assert (binary(f_lo, np.zeros(4)) >= 0).all()
    assert np.allclose(bernoulli(np.array([1e-9, 0.0])), 1.0)


# -- orders ------------------------------------------------------------------------

def test_order_in_dx_is_two_flow_scene(figures):
    """Order in dx, flow scene, Bagnold inlet: BDF2 in x, fixed steps 4, 2, 1 against dx = 1/8."""
    case = load_case(None, ["scene=flow", "chute.length=200", "inlet.velocity.profile=bagnold"])
    ref = march_profiles(case, n=30, dx=0.125)[2]
    errs = []
    for dx in (4.0, 2.0, 1.0):
        c = march_profiles(case, n=30, dx=dx)[2]
        errs.append([abs(c.h[-1] - ref.h[-1]), abs(c.v_avg[-1] - ref.v_avg[-1])])
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    figures.order("h(L), v_avg(L): orders 4-2-1", orders.ravel(), 2.0)


def test_order_in_nxi_is_two_flow_scene(figures):
    """Order in nxi, flow scene: finite volumes in xi, h and v_avg at x = L, N = 25 .. 200 (adaptive x, rtol 1e-8)."""
    case = load_case(None, ["scene=flow", "chute.length=1000"])
    vals = [[c.h[-1], c.v_avg[-1]] for c in (march_profiles(case, n=n, rtol=1e-8)[2] for n in (25, 50, 100, 200))]
    orders = successive_orders(vals)
    figures.order("h(L) orders 25-50-100-200", orders[:, 0], 2.0)
    figures.order("v_avg(L) orders 25-50-100-200", orders[:, 1], 2.0)


def test_order_in_nxi_segregation_scene(figures):
    """Order in nxi, segregation scene: species transport on the frozen flow, Delta y_com at x = L, N = 50 .. 400."""
    case = load_case(None, ["scene=segregation", "chute.length=1000"])
    orders = successive_orders([march_profiles(case, n=n, rtol=1e-8)[2].dycom[-1] for n in (50, 100, 200, 400)])
    figures.order("Delta y_com(L) orders 50-100-200-400", orders, 2.0)


# -- far-field limits -------------------------------------------------------------

def test_flow_tends_to_bagnold_state(figures):
    """Marching flow far field, 29 deg, L = 20000, nxi = 50: h(L) / h_inf - 1, the xi-discretisation error,
    saturated."""
    case = load_case(None, ["scene=flow", "chute.length=20000", "numerics.nxi=50"])
    c = march_profiles(case)[2]
    h_inf = fully_developed(build_model(case)).h_inf
    figures.pin("h(L) / h_inf - 1", c.h[-1] / h_inf - 1)
    figures.below("saturation: |h(L) - h 19 stations before| / h_inf", abs(c.h[-1] - c.h[-20]) / h_inf, 1e-12)


def test_coupled_tends_to_fully_developed_state_of_the_outlet_heavy_flux(figures):
    """Marching coupled far field, 29 deg, L = 1e5, nxi = 50, against the fully developed state of the outlet heavy
    flux."""
    case = load_case(None, ["chute.theta_deg=29", "chute.length=100000", "numerics.nxi=50",
                            "numerics.surface_grading=1"])  # uniform cells, as pinned
    pb, res, c = march_profiles(case)
    fd = mixture_state(case.laws(), pb.column.Q, [float(c.q_H[-1])])
    f = pb.column.split(res.z[-1])[0]["f"]
    f_exact = np.interp(pb.column.grid.xi, fd.profiles["xi"], fd.profiles["f"])
    figures.pin("h(L) / h_inf - 1", c.h[-1] / fd.h_inf - 1)
    figures.pin("max |f - f_inf| at L", np.abs(f - f_exact).max())
    figures.pin("Delta y_com(L) / Delta y_com_inf - 1", c.dycom[-1] / fd.dycom_inf - 1)


def test_segregation_conserves_heavy_flux_and_tends_to_equilibrium(figures):
    """Marching segregation scene, L = 1e5, nxi = 50: the heavy flux conserved, the far field the zero-flux equilibrium.

    The prescribed u is x-independent, so the heavy flux is conserved to round-off."""
    case = load_case(None, ["scene=segregation", "chute.length=100000", "numerics.nxi=50"])
    pb, res, c = march_profiles(case)
    figures.roundoff("heavy flux at every station (relative)", np.abs(c.q_H / c.q_H[0] - 1).max())  # prescribed u
    lim = segregation_limit(build_model(case).kinematics)
    f = pb.column.split(res.z[-1])[0]["f"]
    f_exact = np.interp(pb.column.grid.xi, lim.profiles["xi"], lim.profiles["f"])
    figures.pin("max |f - f_inf| at L", np.abs(f - f_exact).max())
    figures.pin("Delta y_com(L) / Delta y_com_inf - 1", c.dycom[-1] / lim.dycom_inf - 1)


# -- invariants at every station ---------------------------------------------------

def test_flux_constraint_and_bounds_at_every_station(figures):
    """Marching, default case, nxi = 40: the mass flux at every station, f in [0, 1]."""
    case = load_case(None, ["numerics.nxi=40"])  # the default case: coupled r = 2, 25 deg, L = 1000
    pb, res, c = march_profiles(case)
    figures.roundoff("mass flux at every station (relative)", np.abs(c.q / pb.column.Q - 1).max())
    F = pb.column.split(res.z)[0]["f"]
    assert F.min() >= 0.0 and F.max() <= 1.0
    assert np.isfinite(res.z).all()


# -- outputs and failure -----------------------------------------------------------

def test_marching_run_writes_the_shared_outputs(tmp_path):
    case = load_case(None, ["chute.length=200", "numerics.nxi=20"])
    out = run_case(case, "marching", tmp_path / "run", False, quiet)
    s = json.loads((out / "summary.json").read_text())
    for key in ("case", "scene", "method", "mesh", "unknowns", "newton_iterations", "continuation_steps",
                "wall_time_s", "converged", "h_outlet", "v_avg_outlet", "L_flow", "L_seg", "flux_error",
                "species_flux_drift", "f_min", "f_max"):
        assert key in s, key
    assert s["method"] == "marching" and s["converged"] and s["flux_error"] < 1e-10
    lines = (out / "profiles.csv").read_text().splitlines()
    assert lines[0] == "x,h,v_avg,ycom_H,ycom_L,dycom,q,q_H" and len(lines) == s["mesh"]["steps"] + 2
    import pyvista as pv

    grid = pv.read(out / "fields.vtu")
    assert {"u", "f", "P", "gamma_dot", "I", "eta", "v_seg"} <= set(grid.point_data.keys())
    assert grid.n_points == (20 + 2) * (s["mesh"]["steps"] + 1)  # the cell centres, the base and the surface


def test_newton_failure_raises_solver_error_naming_station():
    case = load_case(None, ["chute.length=100", "numerics.nxi=10", "numerics.dx=50", "numerics.newton_max_it=1"])
    with pytest.raises(SolverError, match="station x ="):
        march(case, log=quiet)


def test_baseline_runs_and_is_labelled(tmp_path):
    case = load_case(None, ["chute.length=5"])
    out = run_case(case, "baseline", tmp_path / "baseline", False, quiet)
    s = json.loads((out / "summary.json").read_text())
    assert s["method"] == "baseline" and s["mesh"]["nxi"] == 200 and s["mesh"]["steps"] == 5
    assert s["flux_error"] < 1e-6
    assert (out / "profiles.csv").exists() and (out / "fields.vtu").exists()


@pytest.mark.slow
def test_order_in_nxi_coupled_scene_with_surface_grading(figures):
    """Order in nxi, coupled scene, cells graded 30 towards the surface, N = 50 .. 400.

    The least-squares order of h and Delta y_com at 2; v_avg superconvergent (each at least
    2 - 0.15). On uniform cells the surface boundary layer under the receding inlet surface
    (thickness ~ C/(u |h'|) ~ 0.1 d) is unresolved and the order is only ~1.2."""
    case = load_case(None, ["numerics.surface_grading=30"])
    runs = (march_profiles(case, n=n, rtol=1e-8)[2] for n in (50, 100, 200, 400))
    vals = [[c.h[-1], c.dycom[-1], c.v_avg[-1]] for c in runs]
    fit = fitted_order(vals)
    orders = successive_orders(vals)
    figures.order("h(L), Delta y_com(L): least-squares order", fit[:2], 2.0)
    figures.note("h(L), Delta y_com(L): successive orders", orders[:, :2].T.ravel(), "the least-squares order is")
    figures.above("v_avg(L): successive orders (superconvergent)", orders[:, 2], 2.0 - 0.15)
