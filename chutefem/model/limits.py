r"""Fully developed states: what every solver must reach far downstream.

Far downstream all x-derivatives vanish, tau/P = mu* = tan(theta)/(1 - a tan(theta))
at every depth and I = I* with mu(I*) = mu* (docs/model.md).

* Monodisperse (Bagnold), closed form (bagnold.py), at uniform density rho_c:
  u(y) = u_b + (2/3) I* sqrt(K phi) [h^1.5 - (h - y)^1.5],
  Q = phi rho_c [u_b h + (3/5) C h^2.5],  C = (2/3) I* sqrt(K phi).
* Binary, coupled: gd = I* sqrt(P/rho(f)) and zero net species flux,
  d logit(f)/dy = -B / tau(y), tau = sin(theta) phi m(y), m = int_y^h rho dy',
  B = cos(theta)(r-1)/(6 c b). With the total mass flux Q and the heavy flux
  Q_H fixed this is a two-parameter shooting problem (f at the base, total
  overburden M). Near the free surface logit(f) ~ A ln(h - y): f vanishes as a
  power of the depth. The ODEs are integrated in s = ln(m/M), in which they
  are smooth all the way to the surface (dg/ds = B/(sin(theta) phi rho)).
* Binary under frozen kinematics (segregation scene): the same zero-flux
  equilibrium with tau from the prescribed flow; only f at the base is unknown
  (the prescribed u conserves the heavy flux exactly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import cumulative_simpson, ode, simpson, solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, root

from ..errors import SolverError
from .bagnold import bagnold_coefficient, bagnold_height, bagnold_velocity
from .chute import ChuteModel
from .closures import centres_of_mass
from .kinematics import PrescribedKinematics
from .physics import Laws, expit, logit

S_MIN = -60.0  # ln(m/M) at which the surface is reached for all purposes (e^-60)


@dataclass
class FullyDevelopedState:
    """A fully developed column: scalars for summary.json, profiles for CSV."""

    I_star: float
    h_inf: float
    v_inf: float
    u_surface: float
    Q: float
    Q_H: float | None = None
    ycom_H_inf: float | None = None
    ycom_L_inf: float | None = None
    dycom_inf: float | None = None
    f_base: float | None = None
    profiles: dict[str, np.ndarray] = field(default_factory=dict)

    def summary(self) -> dict:
        keys = ["I_star", "h_inf", "v_inf", "u_surface", "Q", "Q_H", "ycom_H_inf", "ycom_L_inf", "dycom_inf", "f_base"]
        return {k: getattr(self, k) for k in keys if getattr(self, k) is not None}


# -- monodisperse ------------------------------------------------------------

def monodisperse_state(laws: Laws, Q: float, slip: float = 0.0, rho: float = 1.0, n: int = 201) -> FullyDevelopedState:
    h = bagnold_height(Q, laws, slip, rho)
    C = bagnold_coefficient(laws)
    y = h * np.linspace(0.0, 1.0, n)
    u = bagnold_velocity(y, h, laws, slip)
    P = laws.K * laws.phi * rho * (h - y)
    I_star = laws.rheology.inverse(laws.mu_star)
    gd = I_star * np.sqrt(np.clip(P, 0, None) / rho)
    return FullyDevelopedState(
        I_star=I_star, h_inf=h, v_inf=Q / (laws.phi * rho * h), u_surface=slip + C * h**1.5, Q=Q,
        profiles={"y": y, "xi": y / h, "u": u, "P": P, "gd": gd},
    )


# -- binary, coupled ---------------------------------------------------------

def _binary_rhs(laws: Laws, M: float, slip: float):
    I_star = laws.rheology.inverse(laws.mu_star)
    A = laws.B / (laws.sin * laws.phi)
    sqKphi = math.sqrt(laws.K * laws.phi)

    r1 = laws.r - 1.0

    def rhs(s, z):
        y, g, u = z[0], z[1], z[2]
        f = _scalar_expit(g)
        rho = 1.0 + r1 * f  # laws.rho, as floats
        m = M * math.exp(s)
        w = m / rho  # -dy/ds
        gd = I_star * sqKphi * math.sqrt(m / rho)
        return [
            -w,
            A / rho,
            -gd * w,
            -laws.phi * rho * u * w,  # mass flux
            -laws.phi * laws.r * f * u * w,  # heavy mass flux
            -y * f * w,  # int y f dy
            -f * w,  # int f dy
            -u * w,  # int u dy
        ]

    return rhs


def _scalar_expit(g: float) -> float:
    """expit of a float with math (the shooting's right-hand side runs ~1e5 times per state)."""
    return 1.0 / (1.0 + math.exp(-g)) if g > -700.0 else math.exp(g)


def _binary_end(laws: Laws, g0: float, M: float, slip: float) -> np.ndarray:
    """The state at the surface (s = S_MIN) of the column from (g0, M): the shooting's residual.
    Hairer's DOP853 (scipy.integrate.ode, compiled) at the tolerances of ``_integrate_binary``
    (scipy's Python DOP853): the same method, a tenth of the time per integration (measured:
    the fully developed state cost 1.2 s, 2.4 s on a loaded machine, in every run's summary)."""
    integ = ode(_binary_rhs(laws, M, slip)).set_integrator("dop853", rtol=1e-12, atol=1e-14, nsteps=100_000)
    integ.set_initial_value([0.0, g0, slip, 0, 0, 0, 0, 0], 0.0)
    z = integ.integrate(S_MIN)
    if not integ.successful():
        raise SolverError("fully developed binary state: ODE integration failed "
                          f"(DOP853 code {integ.get_return_code()})")
    return z


def _integrate_binary(laws: Laws, g0: float, M: float, slip: float, dense: bool = False):
    sol = solve_ivp(
        _binary_rhs(laws, M, slip), (0.0, S_MIN), [0.0, g0, slip, 0, 0, 0, 0, 0],
        method="DOP853", rtol=1e-12, atol=1e-14, dense_output=dense,
    )
    if not sol.success:
        raise SolverError(f"fully developed binary state: ODE integration failed ({sol.message})")
    return sol


def binary_state(laws: Laws, Q: float, Q_H: float, slip: float = 0.0, n: int = 401) -> FullyDevelopedState:
    """The coupled fully developed column carrying mass flux Q and heavy flux Q_H."""
    r = laws.r
    fbar = Q_H / (r * Q - (r - 1.0) * Q_H)  # flux-weighted heavy fraction
    if not 0.0 < fbar < 1.0:
        raise SolverError(f"heavy flux Q_H = {Q_H:g} is not compatible with Q = {Q:g} and r = {r:g}")
    tail = math.exp(S_MIN)

    def fluxes(p):
        g0, lnM = p
        M = math.exp(lnM)
        return _binary_end(laws, g0, M, slip), M

    def residual(p):
        z, _ = fluxes(p)
        return [z[3] / Q - 1.0, z[4] / Q_H - 1.0]

    rho_bar = laws.rho(fbar)
    h_guess = bagnold_height(Q, laws, slip, rho_bar)
    # start from the well-mixed column; the base is heavier than average
    best = None
    for dg in (0.0, 1.0, 2.0, -1.0, 4.0):
        sol = root(residual, [logit(fbar) + dg, math.log(rho_bar * h_guess)], method="hybr", options={"xtol": 1e-14})
        err = np.max(np.abs(residual(sol.x)))
        if best is None or err < best[1]:
            best = (sol.x, err)
        if err < 1e-11:
            break
    p, err = best
    if err > 1e-9:
        raise SolverError(
            f"fully developed binary state not found (flux residual {err:.1e}) for r = {r:g}: "
            "the equilibrium may be too sharply segregated to represent; check density_ratio, b and c"
        )
    g0, M = p[0], math.exp(p[1])
    sol = _integrate_binary(laws, g0, M, slip, dense=True)
    zend = sol.y[:, -1]
    h = zend[0] + M * tail  # rho -> 1 at the surface
    Fint, Yf, Uint = zend[6], zend[5], zend[7]
    ycom_H, ycom_L = centres_of_mass(h, Fint / h, Yf / (h * h))
    # profiles on an even grid in y: invert y(s), monotone
    s_grid = np.concatenate([np.linspace(0.0, -12.0, 4000), np.linspace(-12.0, S_MIN, 400)[1:]])
    zs = sol.sol(s_grid)
    y_s, u_s = zs[0], zs[2]
    yq = np.linspace(0.0, h, n)
    keep = s_grid > -30.0  # beyond, y is h to machine precision
    g_of_y = CubicSpline(y_s[keep], zs[1][keep])
    f_y = np.append(expit(g_of_y(yq[:-1])), 0.0)
    u_y = CubicSpline(y_s[keep], u_s[keep])(yq)
    u_y[-1] = zend[2]
    m_s = M * np.exp(s_grid)
    P_y = laws.K * laws.phi * np.append(CubicSpline(y_s[keep], m_s[keep])(yq[:-1]), 0.0)
    I_star = laws.rheology.inverse(laws.mu_star)
    gd_y = I_star * np.sqrt(P_y / laws.rho(f_y))
    return FullyDevelopedState(
        I_star=I_star, h_inf=h, v_inf=Uint / h, u_surface=zend[2], Q=Q, Q_H=Q_H,
        ycom_H_inf=ycom_H, ycom_L_inf=ycom_L, dycom_inf=ycom_L - ycom_H, f_base=float(expit(g0)),
        profiles={"y": yq, "xi": yq / h, "u": u_y, "f": f_y, "P": P_y, "gd": gd_y},
    )


# -- binary under frozen kinematics (segregation scene) ----------------------

def frozen_equilibrium(tau_over_depth, h: float, u, laws: Laws, Q_H_vol: float, n: int = 401):
    """Zero-flux f(y) for a frozen stress tau(y) = (h - y) * tau_over_depth(y).

    ``u(y)`` the prescribed velocity, ``Q_H_vol`` the conserved int u f dy.
    Returns (y, f). logit f = g0 - B int_0^y dy'/tau is integrated in
    s = ln(1 - y/h), where the integrand B / tau_over_depth is smooth.
    """
    s = np.concatenate([np.linspace(0.0, -12.0, 6000), np.linspace(-12.0, S_MIN, 400)[1:]])
    y = h * (1.0 - np.exp(s))
    integrand = laws.B / tau_over_depth(y)  # d g / d s
    t = -s  # increasing
    G1 = -cumulative_simpson(integrand[:6000], x=t[:6000], initial=0.0)
    G = np.concatenate([G1, G1[-1] - cumulative_simpson(integrand[5999:], x=t[5999:], initial=0.0)[1:]])
    w = h * np.exp(s)  # -dy/ds
    uu = u(y)

    def heavy(g0):
        f = expit(g0 + G)
        vals = uu * f * w
        return simpson(vals[:6000], x=t[:6000]) + simpson(vals[5999:], x=t[5999:]) - Q_H_vol

    g0 = brentq(heavy, -60.0, 60.0 + abs(G).max(), xtol=1e-13)
    yq = np.linspace(0.0, h, n)
    # interpolate logit f (smooth in the interior) rather than f; f(h) = 0 exactly
    keep = s > -30.0  # beyond, y is h to machine precision
    f = expit(CubicSpline(y[keep], (g0 + G)[keep])(yq[:-1]))
    return yq, np.append(f, 0.0)


# -- per model ---------------------------------------------------------------

def fully_developed(model: ChuteModel) -> FullyDevelopedState:
    """The fully developed state a case tends to, from its inlet fluxes (the flowing window is
    the schema's to check: Case.check_flowing_window)."""
    laws, slip = model.laws, model.inlet.slip
    if model.scene == "flow":
        return monodisperse_state(laws, model.Q, slip)
    if model.scene == "coupled":
        return binary_state(laws, model.Q, model.Q_H, slip)
    return segregation_limit(model.kinematics)


def segregation_limit(kin: PrescribedKinematics) -> FullyDevelopedState:
    """Far-field state of a segregation scene: the frozen flow ``kin``, equilibrium f."""
    laws = kin.laws
    y, f = frozen_equilibrium(kin.tau_over_depth, kin.h, kin.u, laws, kin.heavy_volume_flux)
    u = kin.u(y)
    h = kin.h
    ycom_H, ycom_L = centres_of_mass(h, np.trapezoid(f, y) / h, np.trapezoid(y * f, y) / (h * h))
    return FullyDevelopedState(
        I_star=laws.rheology.inverse(laws.mu_star), h_inf=h, v_inf=float(np.trapezoid(u, y) / h),
        u_surface=float(u[-1]), Q=kin.Q, Q_H=laws.phi * laws.r * kin.heavy_volume_flux,
        ycom_H_inf=ycom_H, ycom_L_inf=ycom_L, dycom_inf=ycom_L - ycom_H, f_base=float(f[0]),
        profiles={"y": y, "xi": y / h, "u": u, "f": f, "P": kin.P(y), "gd": kin.gd(y)},
    )
