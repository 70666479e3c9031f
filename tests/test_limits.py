"""Fully developed limits against independent computations."""

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from chutefem.case_model import build_model
from chutefem.errors import NoSteadyFlowError
from chutefem.loading import load_case
from chutefem.model.bagnold import bagnold_flux, bagnold_height, bagnold_velocity
from chutefem.model.limits import mixture_state, monodisperse_state

TERNARY = ["material.species=[{name: glass, density: 1.0}, {name: alumina, density: 1.6}, {name: steel, density: 3.1}]",
           "inlet.concentration.values={glass: 0.4, alumina: 0.3, steel: 0.3}"]


def inlet_fluxes(case):
    """(Q, the solved species' mass fluxes) of the case's inlet."""
    model = build_model(case)
    return model.Q, model.Q_species


def fully_developed(case):
    from chutefem.model.limits import fully_developed as of_model

    return of_model(build_model(case))


def test_bagnold_closed_form_against_quadrature(figures):
    """Bagnold's closed form against adaptive quadrature of u: the flux, and tau/P = tan(theta)."""
    case = load_case(None, ["scene=flow", "chute.theta_deg=29"])
    laws = case.laws()
    Q, _ = inlet_fluxes(case)
    assert Q == pytest.approx(0.58 * 5.0 * 25.0, rel=1e-14)
    h = bagnold_height(Q, laws)
    flux = laws.phi * quad(lambda y: bagnold_velocity(y, h, laws), 0, h, epsabs=0, epsrel=1e-13)[0]
    figures.roundoff("flux against the quadrature (relative)", abs(flux / Q - 1))  # measured 6.7e-16
    # shear rate of the profile is I* sqrt(P) with P = K phi (h - y): tau/P = tan(theta)
    y = 0.37 * h
    gd = (bagnold_velocity(y + 1e-6, h, laws) - bagnold_velocity(y - 1e-6, h, laws)) / 2e-6
    P = laws.K * laws.phi * (h - y)
    assert laws.shear_stress(gd, P, 1.0) / P == pytest.approx(math.tan(laws.theta), rel=1e-7)


def test_bagnold_with_slip_conserves_flux():
    case = load_case(None, ["scene=flow", "base.slip_velocity=1.5"])
    laws = case.laws()
    Q, _ = inlet_fluxes(case)
    h = bagnold_height(Q, laws, slip=1.5)
    assert bagnold_flux(h, laws, 1.5) == pytest.approx(Q, rel=1e-13)
    assert h < bagnold_height(Q, laws)


def test_limit_theta29_matches_closed_form_h_inf(figures):
    """The monodisperse fully developed state at 29 deg against the closed form of h_inf."""
    case = load_case(None, ["scene=flow", "chute.theta_deg=29"])
    laws = case.laws()
    I = laws.rheology.I0 * (math.tan(laws.theta) - laws.rheology.mu_s) / (laws.rheology.mu_m - math.tan(laws.theta))
    h_closed = (72.5 / (0.4 * 0.58 * I * math.sqrt(math.cos(laws.theta) * 0.58))) ** 0.4
    figures.roundoff("h_inf against the closed form (relative)", abs(fully_developed(case).h_inf / h_closed - 1))


def _shoot_in_y(laws, f_base, M, slip=0.0):
    """Independent check: integrate the BVP in physical y with an implicit method, the log-ratios
    g_i = ln(f_i / f_1) of the solved species from the fractions ``f_base`` at the base."""
    I_star = laws.rheology.inverse(laws.mu_star)
    B1 = math.cos(laws.theta) / (6.0 * laws.c * laws.b)
    r = np.array(laws.ratios)
    n = r.size

    def rhs(y, z):
        m, g, u = z[0], z[1:1 + n], z[1 + n]
        e = np.exp(g)
        f = e / (1.0 + e.sum())
        rho = 1.0 + np.dot(r - 1.0, f)
        gd = I_star * math.sqrt(laws.K * laws.phi * max(m, 0.0) / rho)
        return [-rho, *(-(r - 1.0) * B1 / (laws.sin * laws.phi * max(m, 1e-300))), gd,
                laws.phi * rho * u, *(laws.phi * r * f * u)]

    surface = lambda y, z: z[0] - 1e-11 * M
    surface.terminal = True
    f_base = np.asarray(f_base)
    g0 = np.log(f_base / (1.0 - f_base.sum()))
    sol = solve_ivp(rhs, (0, 10 * M), [M, *g0, slip, 0, *np.zeros(n)], method="Radau", rtol=1e-11, atol=1e-13,
                    events=surface)
    return sol.t_events[0][0], sol.y_events[0][0], n


# the shooting's Radau tolerance (rtol 1e-11) sets the difference: measured 1.86e-11, 1.76e-11, 2.13e-11
SHOOTING = {(2.0, 25.0): 2.5e-11, (1.5, 29.0): 2.5e-11, (2.7, 31.0): 3e-11}
# the mixtures' limits against their independent checks, set by the solvers' tolerances (Radau, the column
# shooting): bounds within 1.5x of the figures measured
TERNARY_SHOOTING = 3e-11
EQUAL_DENSITIES_F = 6e-13


@pytest.mark.parametrize("r,theta", list(SHOOTING))
def test_binary_state_against_shooting_in_y(r, theta, figures):
    """The coupled fully developed boundary-value problem against an independent Radau shooting in y.

    The relative differences of h, Q and Q_H; heavy grains at the base, a power-law depleted top."""
    case = load_case(None, [f"material.density_ratio={r}", f"chute.theta_deg={theta}"])
    laws = case.laws()
    Q, Qs = inlet_fluxes(case)
    st = mixture_state(laws, Q, Qs)
    M = st.profiles["P"][0] / (laws.K * laws.phi)
    h, z, n = _shoot_in_y(laws, st.f_base_species, M)
    diffs = [abs(h / st.h_inf - 1), abs(z[2 + n] / Q - 1), abs(z[3 + n] / Qs[0] - 1)]
    figures.below("h / Q / Q_H (relative)", diffs, SHOOTING[(r, theta)])
    # heavy grains at the base, light at the top; f -> 0 at the surface as a power law
    assert st.profiles["f"][0] > 0.9 and st.profiles["f"][-2] < 0.05
    assert st.dycom_inf > 0
    assert list(np.argsort(st.ycom_inf)) == list(np.argsort(-np.array([1.0, *laws.ratios])))


def test_ternary_state_against_shooting_in_y(figures):
    """The N-species fully developed state against the independent Radau shooting in y (the ternary at
    27 deg): h, Q and every species' flux; the heaviest species at the base, the lightest at the top."""
    case = load_case(None, [*TERNARY, "chute.theta_deg=27"])
    laws = case.laws()
    Q, Qs = inlet_fluxes(case)
    st = mixture_state(laws, Q, Qs)
    M = st.profiles["P"][0] / (laws.K * laws.phi)
    h, z, n = _shoot_in_y(laws, st.f_base_species, M)
    diffs = [abs(h / st.h_inf - 1), abs(z[2 + n] / Q - 1), *np.abs(z[3 + n:] / np.array(Qs) - 1)]
    figures.below("h / Q / the solved species' fluxes (relative)", diffs, TERNARY_SHOOTING)
    f = st.solved_fractions
    assert f[-1][0] > 0.9 and sum(fk[-2] for fk in f) < 0.05
    assert list(np.argsort(st.ycom_inf)) == list(np.argsort(-np.array([1.0, *laws.ratios])))


def test_mixture_state_fractions_are_exponentials_of_one_function_of_depth(figures):
    """f_i = w_i exp(-r_i Lambda) / sum_j w_j exp(-r_j Lambda): ln(f_i / f_j) are all linear in one
    function of depth, with slopes -(r_i - r_j)."""
    case = load_case(None, [*TERNARY, "chute.theta_deg=27"])
    laws = case.laws()
    st = fully_developed(case)
    f = st.fraction_profiles()
    inner = slice(0, -40)  # below the surface layer, where the lightest species' fraction is not 1 - 1e-16
    g2, g3 = (np.log(f[f"f_{n}"][inner] / f["f_glass"][inner]) for n in ("alumina", "steel"))
    r2, r3 = laws.ratios
    Lambda = -g3 / (r3 - 1.0)
    off = np.abs((g2 - g2[0]) + (r2 - 1.0) * (Lambda - Lambda[0])).max() / np.abs(g2 - g2[0]).max()
    figures.roundoff("ln(f_alumina / f_glass) against -(r_2 - 1) Lambda (relative)", off)


def test_mixture_state_of_two_equal_densities_is_the_binary(figures):
    """Two species of equal density behave as one: the ternary [L 1, A 2, B 2] with 0.3 + 0.2 of the heavy
    ones is the binary r = 2 with 0.5, and the heavy ones' ratio is their inlet ratio at every depth."""
    binary = fully_developed(load_case(None, ["material.density_ratio=2.0"]))
    ternary = fully_developed(load_case(None, [
        "material.species=[{name: L, density: 1.0}, {name: A, density: 2.0}, {name: B, density: 2.0}]",
        "inlet.concentration.values={L: 0.5, A: 0.3, B: 0.2}"]))
    fA, fB = ternary.solved_fractions
    inner = slice(0, -1)
    figures.roundoff("h_inf (relative)", abs(ternary.h_inf / binary.h_inf - 1))
    figures.roundoff("Delta y_com_inf (relative)", abs(ternary.dycom_inf / binary.dycom_inf - 1))
    # the column shootings' tolerance, not round-off: two integrations of one state
    figures.below("f_A + f_B against the binary's f (max)", np.abs(fA + fB - binary.profiles["f"]).max(),
                  EQUAL_DENSITIES_F)
    figures.roundoff("f_A / f_B against 1.5 (max)", np.abs(fA[inner] / fB[inner] - 1.5).max())


def test_binary_state_with_r_one_is_bagnold(figures):
    """The binary state at r = 1 is Bagnold's: h_inf, v_inf, and Delta y_com = 0."""
    case = load_case(None, ["material.density_ratio=1.0", "chute.theta_deg=29"])
    st = fully_developed(case)
    mono = monodisperse_state(case.laws(), 72.5)
    figures.roundoff("h_inf / v_inf against Bagnold's (relative)",
                     [abs(st.h_inf / mono.h_inf - 1), abs(st.v_inf / mono.v_inf - 1)])  # 3.7e-14, 3.6e-14
    figures.below("|Delta y_com_inf| [d]", abs(st.dycom_inf), 3e-12)  # the shooting's tolerance: 2.08e-12


def test_segregation_limit_is_zero_flux_equilibrium(figures):
    """The segregation scene's far field is the zero-flux equilibrium of the frozen Bagnold flow.

    Frozen Bagnold flow: tau = sin(theta) phi rho_T (h - y), so the zero-flux
    equilibrium is logit f = g0 + A ln(1 - y/h), A = B / (sin(theta) phi rho_T)."""
    case = load_case(None, ["scene=segregation"])
    st = fully_developed(case)
    laws = case.laws()
    y, f, u = st.profiles["y"], st.profiles["f"], st.profiles["u"]
    A = laws.exclusion_B(laws.r - 1.0) / (laws.sin * laws.phi * laws.rho([0.5]))
    f_base = st.f_base_species[0]
    g0 = math.log(f_base / (1 - f_base))
    exact = 1.0 / (1.0 + np.exp(-(g0 + A * np.log1p(-y[:-1] / st.h_inf))))
    figures.below("max |f - f_exact|", np.max(np.abs(f[:-1] - exact)), 3e-13)  # measured 2.2e-13
    # the prescribed flow conserves int u f dy: the far field carries the inlet's
    heavy = quad(lambda yy: np.interp(yy, y, u) / (1 + math.exp(-(g0 + A * math.log1p(-yy / st.h_inf)))),
                 0, st.h_inf, limit=200)[0]
    # the linear interpolation of u between the 401 profile points sets it (deterministic): -1.0074e-6
    figures.pin("heavy flux of the closed form against Q_H (relative)",
                heavy / (st.Q_species[0] / (laws.phi * laws.r)) - 1)


def test_segregation_limit_of_a_ternary_conserves_every_species_flux(figures):
    """Frozen flow, three species: each species' volume flux int u f_i dy is the inlet's, and the log-ratios
    are linear in ln(1 - y/h) with slopes (r_i - 1) B_1 / (sin(theta) phi rho_T)."""
    case = load_case(None, ["scene=segregation", *TERNARY])
    model = build_model(case)
    st = fully_developed(case)
    laws, kin = case.laws(), model.kinematics
    y, u = st.profiles["y"], st.profiles["u"]
    f = st.solved_fractions
    carried = [quad(lambda yy, fk=fk: np.interp(yy, y, u * fk), 0, st.h_inf, limit=400)[0] / q - 1.0
               for fk, q in zip(f, kin.volume_fluxes)]
    # the linear interpolation of u f_i between the profile points sets it (deterministic): pinned
    figures.pin("each solved species' flux against the inlet's (relative)", carried)
    rest = 1.0 - f[0] - f[1]
    s = np.log1p(-y[1:-20] / st.h_inf)
    slopes = [np.polyfit(s, np.log(fk[1:-20] / rest[1:-20]), 1)[0]
              / (laws.exclusion_B(r - 1.0) / (laws.sin * laws.phi * kin.rho_T)) - 1.0 for fk, r in zip(f, laws.ratios)]
    figures.roundoff("the log-ratios' slopes against the closed form (relative)", np.abs(slopes))


@pytest.mark.parametrize("theta", [20.0, 19.0, 37.7, 38.0, 60.0])
def test_window_rejects_both_ends(theta):
    case = load_case(None, [f"chute.theta_deg={theta}"])
    with pytest.raises(NoSteadyFlowError, match="flowing window 20.16 deg < theta < 37.65 deg"):
        fully_developed(case)


def test_window_accounts_for_anisotropy():
    # with a = 0.5 the window shifts: tan/(1 - a tan) = mu_s at a smaller angle
    case = load_case(None, ["material.a=0.5", "chute.theta_deg=19"])
    lo = math.degrees(math.atan(case.material.mu_s / (1 + 0.5 * case.material.mu_s)))
    assert lo < 19.0
    assert fully_developed(case).h_inf > 0
