r"""Constitutive laws of the dense granular chute model (a mixture of N species of one size), written once.

Every law here works on numpy arrays *and* on UFL expressions: functions that
need an elementary function take the module that provides it (``mod=numpy`` or
``mod=ufl``), the dolfinx-tutorial ``u_ex(mod)`` pattern. No solver or mesh
code lives here.

Scales (docs/model.md): length d, velocity sqrt(g d), time sqrt(d/g), density
rho_L (the lightest species'), stress rho_L g d. Every quantity below is nondimensional.

The species i = 1..N have density ratios r_i = rho_i / rho_L; species 1, the lightest,
is the reference (r_1 = 1) whose fraction is the remainder f_1 = 1 - sum_{i>1} f_i, and
``Laws.ratios`` holds r_2..r_N (the solved species; the binary's (r,), a monodisperse
flow's ()). A binary mixture is N = 2 with f = f_2 the heavy fraction.

    rho     = 1 + sum_{i>1} (r_i - 1) f_i              mixture density
    P       = K phi m,  K = cos(theta) (1 - a tan(theta)),
              m = integral_y^h rho dy'                 pressure (m: overburden)
    I       = |gd| / sqrt(P / rho)                     inertial number
    mu(I)   = mu_s + (mu_m - mu_s) I / (I + I0)        mu(I) rheology
    tau     = mu(I) P sign(gd)                         shear stress
    eta     = tau / gd = mu(I) P / |gd|                effective viscosity
    S(dr)   = cos(theta) dr / (6 c eta)                segregation coefficient of a density
              difference dr: v_seg,i = -S(r_i - rho); a pair (i, j) segregates with
              S(r_i - r_j) (the binary's S = S(r - 1), v_seg,H = -S (1 - f))
    D       = b |gd|                                   diffusivity

Regularisation (the only one; documented because it is a modelling choice):
|gd| is replaced by ``gd_r = sqrt(gd**2 + delta**2)`` with the shear-rate floor
``delta`` (default 1e-6 sqrt(g/d), ~1e-5 of the smallest shear rate resolved on
the finest meshes used). It makes tau smooth through gd = 0 (the mu_s yield
term is otherwise a sign jump) and keeps eta, D finite where the flow is
locally plug-like. The free-surface limit P -> 0 needs no regularisation: mu is
evaluated as ``gd_r sqrt(rho) / (gd_r sqrt(rho) + I0 sqrt(P))``, finite at
P = 0 (mu -> mu_m, tau -> 0); only S ~ 1/P is singular there, which is the
physics (segregation becomes infinitely fast against a vanishing viscosity)
and is handled by the discretisations (logit unknown, integrable quadrature).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.special import expit as _np_expit

DEFAULT_SHEAR_RATE_FLOOR = 1.0e-6


@dataclass(frozen=True)
class Rheology:
    """The mu(I) law of Jop, Forterre & Pouliquen (2006)."""

    mu_s: float
    mu_m: float
    I0: float

    def mu(self, I):
        """Friction coefficient; written without 1/I so that I = 0 is regular."""
        return self.mu_s + (self.mu_m - self.mu_s) * I / (I + self.I0)

    def inverse(self, mu_target: float) -> float:
        """The inertial number I with mu(I) = mu_target (mu_s < mu_target < mu_m)."""
        return self.I0 * (mu_target - self.mu_s) / (self.mu_m - mu_target)


@dataclass(frozen=True)
class Laws:
    """Constitutive laws of one case: chute angle, grains, closures.

    ``theta`` in radians. ``ratios`` are the density ratios r_i = rho_i/rho_L of the solved
    species i = 2..N (the lightest, the reference, has r_1 = 1): (r,) for a binary mixture,
    () for a monodisperse flow. ``delta`` is the shear-rate floor described in the module
    docstring.
    """

    theta: float
    phi: float
    rheology: Rheology
    ratios: tuple = ()
    a: float = 0.0
    b: float = 0.041
    c: float = 3.0
    delta: float = DEFAULT_SHEAR_RATE_FLOOR

    # -- geometry of gravity -------------------------------------------------
    # theta is a float (math: every numpy result as before, to the bit) or, when the FEM
    # differentiates with respect to it, a UFL field (ufl.sin, ...): see _elementary
    @property
    def sin(self):
        return _elementary(self.theta).sin(self.theta)

    @property
    def cos(self):
        return _elementary(self.theta).cos(self.theta)

    @property
    def K(self):
        """P = K * phi * overburden: cos(theta) (1 - a tan(theta))."""
        m = _elementary(self.theta)
        return m.cos(self.theta) * (1.0 - self.a * m.tan(self.theta))

    @property
    def mu_star(self):
        """tau/P in any fully developed state: tan(theta) / (1 - a tan(theta))."""
        t = _elementary(self.theta).tan(self.theta)
        return t / (1.0 - self.a * t)

    @property
    def r(self) -> float:
        """The largest density ratio (the binary's r = rho_H/rho_L; 1 without species): numbers only."""
        return max((float(v) for v in self.ratios), default=1.0)

    def exclusion_B(self, dr):
        """S/D = B/tau for the density difference dr of a pair: B = cos(theta) dr / (6 c b)
        (the binary's B, dr = r - 1)."""
        return self.cos * dr / (6.0 * self.c * self.b)

    # -- laws ----------------------------------------------------------------
    def rho(self, fractions):
        """Mixture density 1 + sum_i (r_i - 1) f_i of the solved species' ``fractions`` (in units of rho_L)."""
        return mixture_density(fractions, self.ratios)

    def pressure(self, overburden):
        """P = K phi * integral_y^h rho dy' (overburden in physical y)."""
        return self.K * self.phi * overburden

    def abs_shear_rate(self, gd, mod=np):
        """|gd| regularised by the shear-rate floor delta."""
        return mod.sqrt(gd * gd + self.delta**2)

    def inertial_number(self, gd, P, rho, mod=np):
        """I = |gd| sqrt(rho / P): infinite at P = 0 (use only for output)."""
        return self.abs_shear_rate(gd, mod) * mod.sqrt(rho / P)

    def friction(self, gd, P, rho, mod=np):
        """mu(I) evaluated without dividing by P: finite (mu_m) at P = 0."""
        rg = self.abs_shear_rate(gd, mod) * mod.sqrt(rho)
        rh = self.rheology
        return rh.mu_s + (rh.mu_m - rh.mu_s) * rg / (rg + rh.I0 * mod.sqrt(P))

    def shear_stress(self, gd, P, rho, mod=np):
        """tau = mu(I) P gd / |gd|_r (smooth, odd in gd)."""
        return self.friction(gd, P, rho, mod) * P * gd / self.abs_shear_rate(gd, mod)

    def viscosity(self, gd, P, rho, mod=np):
        """eta = mu(I) P / |gd|_r."""
        return self.friction(gd, P, rho, mod) * P / self.abs_shear_rate(gd, mod)

    def segregation_coefficient(self, gd, P, rho, dr, mod=np):
        """S = cos(theta) dr/(6 c eta) of the density difference dr; singular like 1/P at the free surface."""
        return (self.cos * dr / (6.0 * self.c)) * self.abs_shear_rate(gd, mod) / (
            self.friction(gd, P, rho, mod) * P
        )

    def segregation_from_viscosity(self, dr, eta):
        """S = cos(theta) dr/(6 c eta) for a known viscosity (a prescribed, frozen flow)."""
        return self.cos * dr / (6.0 * self.c * eta)

    def segregation_velocity(self, r_i, gd, P, rho, mod=np):
        """Segregation velocity of a species of density ratio r_i in a mixture of density rho,
        v_seg,i = -S(r_i - rho) (negative: down; the binary's heavy species: -S (1 - f))."""
        return -self.segregation_coefficient(gd, P, rho, r_i - rho, mod)

    def diffusivity(self, gd, mod=np):
        """D = b |gd|_r (d = 1)."""
        return self.b * self.abs_shear_rate(gd, mod)


def _elementary(theta):
    """The module of sin, cos, tan for theta: math for a number, ufl for a UFL expression
    (a parameter held as a field, so that the FEM can differentiate with respect to it)."""
    if isinstance(theta, numbers.Real):
        return math
    import ufl  # only a UFL theta gets here: the numpy users never import it

    return ufl


def mixture_density(fractions, ratios):
    """1 + sum_i (r_i - 1) f_i over the solved species (``fractions``, ``ratios`` aligned; numpy or UFL),
    summed in order: the binary's 1 + (r - 1) f exactly."""
    if len(fractions) != len(ratios):
        raise ValueError(f"{len(fractions)} fractions for {len(ratios)} density ratios")
    rho = 1.0
    for f, r in zip(fractions, ratios):
        rho = rho + (r - 1.0) * f
    return rho


def flowing_window_deg(rheology: Rheology, a: float) -> tuple[float, float]:
    """Inclinations (degrees) bounding steady flow: tan/(1 - a tan) = mu_s and = mu_m."""
    lo = math.degrees(math.atan(rheology.mu_s / (1.0 + a * rheology.mu_s)))
    hi = math.degrees(math.atan(rheology.mu_m / (1.0 + a * rheology.mu_m)))
    return lo, hi


def logit(f, mod=np):
    """log(f / (1 - f)): the bounds-preserving unknown used for f."""
    return np.log(f / (1.0 - f)) if mod is np else mod.ln(f / (1.0 - f))


def expit(g, mod=np):
    """Inverse of logit, f = 1 / (1 + exp(-g)) in (0, 1) (overflow-safe on real numpy data;
    complex data, a complex step, take the formula itself)."""
    if mod is not np:
        return 1.0 / (1.0 + mod.exp(-g))
    return 1.0 / (1.0 + np.exp(-g)) if np.iscomplexobj(g) else _np_expit(g)
