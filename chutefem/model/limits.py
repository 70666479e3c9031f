r"""Fully developed states: what every solver must reach far downstream.

Far downstream all x-derivatives vanish, tau/P = mu* = tan(theta)/(1 - a tan(theta))
at every depth and I = I* with mu(I*) = mu* (docs/model.md).

* Monodisperse (Bagnold), closed form (bagnold.py), at uniform density rho_c:
  u(y) = u_b + (2/3) I* sqrt(K phi) [h^1.5 - (h - y)^1.5],
  Q = phi rho_c [u_b h + (3/5) C h^2.5],  C = (2/3) I* sqrt(K phi).
* A mixture of N species, coupled: gd = I* sqrt(P/rho) and zero net flux of every species,
  d ln(f_i/f_j)/dy = -(r_i - r_j) B_1 / tau(y), tau = sin(theta) phi m(y),
  m = int_y^h rho dy', B_1 = cos(theta)/(6 c b): f_i = w_i exp(-r_i Lambda) / sum_j w_j
  exp(-r_j Lambda) with Lambda = int_0^y B_1/tau. With the total mass flux Q and the N - 1
  species fluxes fixed this is an N-parameter shooting problem (the log-ratios
  g_i = ln(f_i/f_b) at the base, b the lightest species present, and the total overburden M).
  Near the free surface the lightest species takes over: g_i ~ (r_i - r_b) A ln(h - y), the
  others vanish as powers of the depth. The ODEs are integrated in s = ln(m/M), in which they
  are smooth all the way to the surface (dg_i/ds = (r_i - r_b) B_1/(sin(theta) phi rho)).
  The binary is N = 2, g = logit f.
* Under frozen kinematics (segregation scene): the same zero-flux equilibrium with tau from
  the prescribed flow; only the log-ratios at the base are unknown (the prescribed u conserves
  every species' flux exactly).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import cumulative_simpson, ode, simpson, solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, root

from ..errors import SolverError
from .bagnold import bagnold_coefficient, bagnold_height, bagnold_velocity
from .chute import ChuteModel
from .closures import centres_of_mass, remainder
from .kinematics import PrescribedKinematics
from .physics import Laws, expit

S_MIN = -60.0  # ln(m/M) at which the surface is reached for all purposes (e^-60)
ABSENT = 1e-12  # a species whose share of the flux is below this is not carried (its fraction is 0)


@dataclass
class FullyDevelopedState:
    """A fully developed column: scalars for summary.json, profiles for CSV.

    With species: ``Q_species`` the solved species' mass fluxes, ``ycom_inf`` every species' centre
    of mass (the reference first; None for a species the column does not carry),
    ``f_base_species`` the solved species' fractions at the base, ``ratios`` every species' density
    ratio and ``names`` their names (fully_developed sets them from the model's mixture);
    ``solved_fractions`` the solved species' fraction profiles. A binary's profiles have "f", the
    heavy fraction, as the binary always had."""

    I_star: float
    h_inf: float
    v_inf: float
    u_surface: float
    Q: float
    Q_species: tuple | None = None
    ycom_inf: tuple | None = None
    f_base_species: tuple | None = None
    ratios: tuple | None = None
    names: tuple | None = None
    profiles: dict = field(default_factory=dict)
    solved_fractions: tuple | None = None

    @property
    def heaviest(self) -> int | None:
        return None if self.ratios is None else max(range(len(self.ratios)), key=lambda i: (self.ratios[i], i))

    @property
    def dycom_inf(self) -> float | None:
        """y_com of the lightest species minus that of the heaviest (the binary's y_com,L - y_com,H)."""
        if self.ycom_inf is None or self.ycom_inf[0] is None or self.ycom_inf[self.heaviest] is None:
            return None
        return self.ycom_inf[0] - self.ycom_inf[self.heaviest]

    # a binary's numbers by their binary names (None unless the column has exactly two species)
    def _binary(self, values, index: int):
        return values[index] if values is not None and self.ycom_inf is not None and len(self.ycom_inf) == 2 else None

    @property
    def Q_H(self) -> float | None:
        """A binary's heavy mass flux."""
        return self._binary(self.Q_species, 0)

    @property
    def ycom_H_inf(self) -> float | None:
        """A binary's heavy centre of mass."""
        return self._binary(self.ycom_inf, 1)

    @property
    def ycom_L_inf(self) -> float | None:
        """A binary's light centre of mass."""
        return self._binary(self.ycom_inf, 0)

    @property
    def f_base(self) -> float | None:
        """A binary's heavy fraction at the base."""
        return self._binary(self.f_base_species, 0)

    def summary(self) -> dict:
        out = {k: getattr(self, k) for k in ("I_star", "h_inf", "v_inf", "u_surface", "Q")}
        if self.ycom_inf is None:
            return out
        if len(self.ycom_inf) == 2:  # the binary's keys
            out.update(Q_H=self.Q_H, ycom_H_inf=self.ycom_H_inf, ycom_L_inf=self.ycom_L_inf,
                       dycom_inf=self.dycom_inf, f_base=self.f_base)
        else:
            out["dycom_inf"] = self.dycom_inf
        names = self.names or tuple(f"species_{i + 1}" for i in range(len(self.ycom_inf)))
        out["species"] = {name: {"density_ratio": self.ratios[i], "ycom_inf": self.ycom_inf[i],
                                 **({"Q": self.Q_species[i - 1], "f_base": self.f_base_species[i - 1]} if i else {})}
                          for i, name in enumerate(names)}
        return out

    def fraction_profiles(self) -> dict:
        """Every species' fraction across the layer by name, "f_<name>" (the reference first)."""
        solved = self.solved_fractions
        names = self.names or tuple(f"species_{i + 1}" for i in range(len(solved) + 1))
        return {f"f_{n}": v for n, v in zip(names, (remainder(solved), *solved))}


def binary_fraction(solved) -> dict:
    """{"f": the heavy fraction} of a binary's ``solved`` fraction profiles ({} for more species)."""
    return {"f": solved[0]} if len(solved) == 1 else {}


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


# -- a mixture, coupled ----------------------------------------------------

def _fractions_of_logs(gs, exp=math.exp, log=math.log):
    """The fractions (f_k) of the species whose log-ratios to a base species are ``gs`` (the base's
    fraction is the remainder): f_k = expit(g_k - ln(1 + sum_{j != k} e^{g_j})), overflow-safe; for
    one log-ratio (a binary) expit(g) itself. Floats (``exp``, ``log`` from math)."""
    out = []
    for k, g in enumerate(gs):
        others = [gj for j, gj in enumerate(gs) if j != k]
        lse = 0.0
        if others:
            top = max(0.0, *others)
            lse = top + log(exp(-top) + sum(exp(gj - top) for gj in others))
        out.append(_scalar_expit(g - lse))
    return out


def fractions_of_logs(gs: np.ndarray) -> np.ndarray:
    """``_fractions_of_logs`` on arrays: gs of shape (n, ...) -> fractions of shape (n, ...)."""
    gs = np.asarray(gs, dtype=float)
    out = np.empty_like(gs)
    for k in range(gs.shape[0]):
        others = np.delete(gs, k, axis=0)
        lse = np.logaddexp.reduce(np.concatenate([np.zeros((1,) + gs.shape[1:]), others]), axis=0) \
            if others.size else 0.0
        out[k] = expit(gs[k] - lse)
    return out


@dataclass(frozen=True)
class _Present:
    """The species a fully developed column carries (a species without flux has f = 0 everywhere):
    ``base`` the lightest of them, whose fraction is the remainder of the column's ODEs, and
    ``others`` the rest (indices into the ratios (1, *laws.ratios): 0 the reference)."""

    ratios: tuple
    base: int
    others: tuple

    @classmethod
    def of(cls, ratios, amounts) -> _Present:
        """``amounts``: how much of every species the column carries (fluxes or fractions), the
        reference first."""
        alive = [i for i, q in enumerate(amounts) if q > ABSENT]
        base = min(alive, key=lambda i: (ratios[i], i))
        return cls(tuple(ratios), base, tuple(i for i in alive if i != base))

    def solved_fractions(self, f_others, n_solved: int):
        """The fractions of the solved species 1..n_solved (0 for those absent) from those of
        ``others``; the base's is the remainder."""
        f = [0.0] * (n_solved + 1)
        rest = 1.0
        for i, fk in zip(self.others, f_others):
            f[i] = fk
            rest = rest - fk
        f[self.base] = rest
        return f[1:]


def _mixture_rhs(laws: Laws, M: float, slip: float, present: _Present):
    I_star = laws.rheology.inverse(laws.mu_star)
    sqKphi = math.sqrt(laws.K * laws.phi)
    rb = present.ratios[present.base]
    A = [laws.exclusion_B(present.ratios[i] - rb) / (laws.sin * laws.phi) for i in present.others]
    rho_weights = [(i, present.ratios[i] - 1.0) for i in (present.base, *present.others) if i > 0]
    rs = [present.ratios[i] for i in present.others]
    n = len(present.others)

    def rhs(s, z):
        y, g, u = z[0], z[1:1 + n], z[1 + n]
        f = _fractions_of_logs(g)
        f_of = dict(zip(present.others, f))
        if present.base > 0:
            f_of[present.base] = 1.0 - sum(f)
        rho = 1.0
        for i, w1 in rho_weights:  # laws.rho, as floats
            rho = rho + w1 * f_of[i]
        m = M * math.exp(s)
        w = m / rho  # -dy/ds
        gd = I_star * sqKphi * math.sqrt(m / rho)
        return [
            -w,
            *(Ak / rho for Ak in A),
            -gd * w,
            -laws.phi * rho * u * w,  # mass flux
            *(-laws.phi * rk * fk * u * w for rk, fk in zip(rs, f)),  # the species' mass fluxes
            *(-y * fk * w for fk in f),  # int y f_k dy
            *(-fk * w for fk in f),  # int f_k dy
            -u * w,  # int u dy
        ]

    return rhs


def _scalar_expit(g: float) -> float:
    """expit of a float with math (the shooting's right-hand side runs ~1e5 times per state)."""
    return 1.0 / (1.0 + math.exp(-g)) if g > -700.0 else math.exp(g)


def _column_start(g0, slip: float, n: int) -> list:
    return [0.0, *g0, slip, 0] + [0] * (3 * n) + [0]


def _mixture_end(laws: Laws, g0, M: float, slip: float, present: _Present) -> np.ndarray:
    """The state at the surface (s = S_MIN) of the column from (g0, M): the shooting's residual.
    Hairer's DOP853 (scipy.integrate.ode, compiled) at the tolerances of ``_integrate_mixture``
    (scipy's Python DOP853): the same method, about a tenth of the time per integration, which
    matters because every run's summary computes the fully developed state."""
    integ = ode(_mixture_rhs(laws, M, slip, present)).set_integrator("dop853", rtol=1e-12, atol=1e-14,
                                                                     nsteps=100_000)
    integ.set_initial_value(_column_start(g0, slip, len(present.others)), 0.0)
    z = integ.integrate(S_MIN)
    if not integ.successful():
        raise SolverError("fully developed state: ODE integration failed "
                          f"(DOP853 code {integ.get_return_code()})")
    return z


def _integrate_mixture(laws: Laws, g0, M: float, slip: float, present: _Present, dense: bool = False):
    sol = solve_ivp(
        _mixture_rhs(laws, M, slip, present), (0.0, S_MIN), _column_start(g0, slip, len(present.others)),
        method="DOP853", rtol=1e-12, atol=1e-14, dense_output=dense,
    )
    if not sol.success:
        raise SolverError(f"fully developed state: ODE integration failed ({sol.message})")
    return sol


def flux_weighted_fractions(ratios, Q: float, Q_species) -> list:
    """The solved species' fractions of the volume flux carried with mass flux Q and species mass
    fluxes Q_species: f_k = Q_k / (r_k Q - sum_j (r_j - 1) (r_k / r_j) Q_j) (the binary's
    Q_H / (r Q - (r - 1) Q_H))."""
    out = []
    for rk, Qk in zip(ratios, Q_species):
        den = rk * Q
        for rj, Qj in zip(ratios, Q_species):
            den = den - (rj - 1.0) * (rk / rj) * Qj
        out.append(Qk / den)
    return out


def mixture_state(laws: Laws, Q: float, Q_species, slip: float = 0.0, n: int = 401) -> FullyDevelopedState:
    """The coupled fully developed column carrying mass flux Q and the solved species' mass fluxes
    ``Q_species`` (aligned with ``laws.ratios``)."""
    ratios = (1.0, *laws.ratios)
    fbar = flux_weighted_fractions(laws.ratios, Q, Q_species)
    rest = remainder(fbar)
    if not all(-ABSENT <= v < 1.0 for v in (rest, *fbar)) or min(Q_species, default=0.0) < 0.0:
        raise SolverError(f"species fluxes {[float(q) for q in Q_species]} are not compatible with Q = {Q:g} "
                          f"and density ratios {laws.ratios}")
    present = _Present.of(ratios, (rest, *fbar))
    f_all = (rest, *fbar)
    rb = ratios[present.base]
    spread = max((ratios[i] for i in present.others), default=rb) - rb or 1.0  # no spread: any scale
    n_o = len(present.others)
    Q_present = [Q_species[i - 1] for i in present.others]

    def residual(p):
        z = _mixture_end(laws, p[:n_o], math.exp(p[n_o]), slip, present)
        return [z[2 + n_o] / Q - 1.0, *(z[3 + n_o + k] / Qk - 1.0 for k, Qk in enumerate(Q_present))]

    rho_bar = laws.rho(fbar)
    h_guess = bagnold_height(Q, laws, slip, rho_bar)
    # start from the well-mixed column; the base is richer in the heavier species than the average
    best = None
    for dg in (0.0, 1.0, 2.0, -1.0, 4.0):
        g_start = [np.log(f_all[i] / f_all[present.base]) + dg * ((ratios[i] - rb) / spread) for i in present.others]
        sol = root(residual, [*g_start, math.log(rho_bar * h_guess)], method="hybr", options={"xtol": 1e-14})
        err = np.max(np.abs(residual(sol.x)))
        if best is None or err < best[1]:
            best = (sol.x, err)
        if err < 1e-11:
            break
    p, err = best
    if err > 1e-9:
        raise SolverError(
            f"fully developed state not found (flux residual {err:.1e}) for density ratios {laws.ratios}: "
            "the equilibrium may be too sharply segregated to represent; check the densities, b and c"
        )
    g0, M = p[:n_o], math.exp(p[n_o])
    sol = _integrate_mixture(laws, g0, M, slip, present, dense=True)
    return _mixture_column(laws, Q, Q_species, sol, (g0, M), present, n)


def _mixture_column(laws: Laws, Q, Q_species, sol, start, present: _Present, n) -> FullyDevelopedState:
    """The fully developed state of the converged shooting from ``start`` = (g0, M): scalars and
    profiles on an even grid in y."""
    g0, M = start
    tail = math.exp(S_MIN)
    n_o, n_s = len(present.others), len(laws.ratios)
    zend = sol.y[:, -1]
    h = zend[0] + M * tail / present.ratios[present.base]  # the base species at the surface
    Yf, Fint, Uint = zend[3 + 2 * n_o:3 + 3 * n_o], zend[3 + 3 * n_o:3 + 4 * n_o], zend[-1]
    ycom = centres_of_mass(h, [F / h for F in Fint], [Y / (h * h) for Y in Yf])
    ycom_all = [None] * (n_s + 1)
    for i, yc in zip((*present.others, present.base), ycom):
        ycom_all[i] = float(yc)
    # profiles on an even grid in y: invert y(s), monotone
    s_grid = np.concatenate([np.linspace(0.0, -12.0, 4000), np.linspace(-12.0, S_MIN, 400)[1:]])
    zs = sol.sol(s_grid)
    y_s, u_s = zs[0], zs[1 + n_o]
    yq = np.linspace(0.0, h, n)
    keep = s_grid > -30.0  # beyond, y is h to machine precision
    gs = np.array([CubicSpline(y_s[keep], zs[1 + k][keep])(yq[:-1]) for k in range(n_o)]).reshape(n_o, -1)
    f_o = fractions_of_logs(gs)
    # (a species the column does not carry: 0; at the surface only the base species is left)
    f_y = [np.append(np.broadcast_to(v, (n - 1,)), 1.0 if i == present.base else 0.0)
           for i, v in enumerate(present.solved_fractions(list(f_o), n_s), start=1)]
    u_y = CubicSpline(y_s[keep], u_s[keep])(yq)
    u_y[-1] = zend[1 + n_o]
    m_s = M * np.exp(s_grid)
    P_y = laws.K * laws.phi * np.append(CubicSpline(y_s[keep], m_s[keep])(yq[:-1]), 0.0)
    I_star = laws.rheology.inverse(laws.mu_star)
    gd_y = I_star * np.sqrt(P_y / laws.rho(f_y))
    f_base = present.solved_fractions(list(fractions_of_logs(np.reshape(g0, (n_o, 1)))[:, 0]), n_s)
    return FullyDevelopedState(
        I_star=I_star, h_inf=h, v_inf=Uint / h, u_surface=zend[1 + n_o], Q=Q, Q_species=tuple(Q_species),
        ycom_inf=tuple(ycom_all), f_base_species=tuple(float(v) for v in f_base), ratios=present.ratios,
        profiles={"y": yq, "xi": yq / h, "u": u_y, **binary_fraction(f_y), "P": P_y, "gd": gd_y},
        solved_fractions=tuple(f_y),
    )


# -- under frozen kinematics (segregation scene) ------------------------------

def frozen_equilibrium(tau_over_depth, h: float, u, laws: Laws, volume_fluxes, n: int = 401):
    """Zero-flux fractions f_k(y) of the solved species for a frozen stress tau(y) = (h - y) *
    tau_over_depth(y).

    ``u(y)`` the prescribed velocity, ``volume_fluxes`` the conserved int u f_k dy of the solved
    species. Returns (y, (f_k)). The log-ratios to the lightest species present,
    ln(f_k / f_b) = g0_k - (r_k - r_b) B_1 int_0^y dy'/tau, are integrated in s = ln(1 - y/h), where
    the integrand B / tau_over_depth is smooth; g0 from the fluxes (one: a bracketed root)."""
    s = np.concatenate([np.linspace(0.0, -12.0, 6000), np.linspace(-12.0, S_MIN, 400)[1:]])
    y = h * (1.0 - np.exp(s))
    t = -s  # increasing
    w = h * np.exp(s)  # -dy/ds
    uu = u(y)
    total = simpson(uu[:6000] * w[:6000], x=t[:6000]) + simpson(uu[5999:] * w[5999:], x=t[5999:])
    fluxes = (total - sum(volume_fluxes), *volume_fluxes)
    present = _Present.of((1.0, *laws.ratios), fluxes)
    rb = present.ratios[present.base]
    G = []
    for i in present.others:
        integrand = laws.exclusion_B(present.ratios[i] - rb) / tau_over_depth(y)  # d g / d s
        G1 = -cumulative_simpson(integrand[:6000], x=t[:6000], initial=0.0)
        G.append(np.concatenate([G1, G1[-1] - cumulative_simpson(integrand[5999:], x=t[5999:], initial=0.0)[1:]]))
    G = np.array(G).reshape(len(present.others), -1)
    targets = [fluxes[i] for i in present.others]

    def carried(g0):
        f = fractions_of_logs(np.asarray(g0, float).reshape(-1, 1) + G)
        vals = uu * f * w
        return simpson(vals[:, :6000], x=t[:6000], axis=-1) + simpson(vals[:, 5999:], x=t[5999:], axis=-1) - targets

    if len(targets) == 1:
        g0 = np.array([brentq(lambda g: carried([g])[0], -60.0, 60.0 + abs(G).max(), xtol=1e-13)])
    elif targets:
        g0 = root(carried, np.log(np.asarray(targets) / fluxes[present.base]), method="hybr",
                  options={"xtol": 1e-13}).x
    else:
        g0 = np.zeros(0)
    yq = np.linspace(0.0, h, n)
    # interpolate the log-ratios (smooth in the interior) rather than f; at y = h only the base is left
    keep = s > -30.0  # beyond, y is h to machine precision
    gq = np.array([CubicSpline(y[keep], (g0k + Gk)[keep])(yq[:-1]) for g0k, Gk in zip(g0, G)]).reshape(len(g0), -1)
    f_o = fractions_of_logs(gq)
    f = present.solved_fractions(list(f_o), len(laws.ratios))
    top = [1.0 if i == present.base else 0.0 for i in range(1, len(laws.ratios) + 1)]
    return yq, tuple(np.append(np.broadcast_to(fk, (n - 1,)), t_k) for fk, t_k in zip(f, top))


# -- per model ---------------------------------------------------------------

def fully_developed(model: ChuteModel) -> FullyDevelopedState:
    """The fully developed state a case tends to, from its inlet fluxes (the flowing window is
    the schema's to check: Case.check_flowing_window)."""
    laws, slip = model.laws, model.inlet.slip
    if model.scene == "flow":
        return monodisperse_state(laws, model.Q, slip)
    if model.scene == "coupled":
        state = mixture_state(laws, model.Q, model.Q_species, slip)
    else:
        state = segregation_limit(model.kinematics)
    return dataclasses.replace(state, names=model.mixture.names)


def segregation_limit(kin: PrescribedKinematics) -> FullyDevelopedState:
    """Far-field state of a segregation scene: the frozen flow ``kin``, equilibrium fractions."""
    laws = kin.laws
    y, f = frozen_equilibrium(kin.tau_over_depth, kin.h, kin.u, laws, kin.volume_fluxes)
    u = kin.u(y)
    h = kin.h
    means = [np.trapezoid(fk, y) / h for fk in f]
    present = [m > 0.0 for m in (remainder(means), *means)]
    ycom = centres_of_mass(h, means, [np.trapezoid(y * fk, y) / (h * h) for fk in f])
    ycom = (ycom[-1], *ycom[:-1])  # the reference first
    return FullyDevelopedState(
        I_star=laws.rheology.inverse(laws.mu_star), h_inf=h, v_inf=float(np.trapezoid(u, y) / h),
        u_surface=float(u[-1]), Q=kin.Q,
        Q_species=tuple(laws.phi * r * q for r, q in zip(laws.ratios, kin.volume_fluxes)),
        ycom_inf=tuple(float(v) if ok else None for v, ok in zip(ycom, present)),
        f_base_species=tuple(float(fk[0]) for fk in f), ratios=(1.0, *laws.ratios),
        profiles={"y": y, "xi": y / h, "u": u, **binary_fraction(f), "P": kin.P(y), "gd": kin.gd(y)},
        solved_fractions=tuple(f),
    )
