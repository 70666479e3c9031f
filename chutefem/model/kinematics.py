"""Prescribed kinematics of a segregation scene (docs/model.md, Scenes).

The flow is frozen: u, gd, P and eta come from the prescribed flow at the
well-mixed density rho(f_T) (f_T: depth averages of the inlet fractions),
so segregation does not feed back. The inlet fraction profiles are mapped onto the
prescribed layer by xi = y/h.

- ``fully_developed``: the Bagnold state carrying the inlet's mass flux Q at
  density rho(f_T); h = h_inf (the paper's "without intercoupling" runs).
- ``uniform_shear``: u = u_b + gd0 y on h = h0, u_b = slip_fraction times the
  inlet free-surface velocity u0(h0), gd0 = shear_rate (default: the inlet's
  mean shear rate (u0(h0) - u0(0))/h0); the paper's basal-slip experiments.

Like physics.py, the fields take ``mod`` (numpy or ufl) so that the FEM and
the marching solver use the same formulas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import simpson

from .bagnold import bagnold_coefficient, bagnold_height
from .inlet import InletState
from .physics import Laws


@dataclass(frozen=True)
class PrescribedKinematics:
    kind: str
    laws: Laws
    h: float
    rho_T: float
    slip: float
    C: float = 0.0  # Bagnold coefficient (fully_developed)
    gd0: float = 0.0  # shear rate (uniform_shear)
    Q: float = 0.0  # mass flux of the prescribed flow at density rho_T
    volume_fluxes: tuple = ()  # int u f_i dy of the solved species at the inlet: conserved exactly
    f_inlet: tuple = ()  # the solved species' f at x = 0 on the prescribed column, functions of y

    def depth(self, y, mod=np):
        d = self.h - y
        return np.clip(d, 0.0, None) if mod is np else d

    def u(self, y, mod=np):
        if self.kind == "fully_developed":
            return self.slip + self.C * (self.h**1.5 - self.depth(y, mod) ** 1.5)
        return self.slip + self.gd0 * y

    def gd(self, y, mod=np):
        if self.kind == "fully_developed":
            I_star = self.laws.rheology.inverse(self.laws.mu_star)
            return I_star * mod.sqrt(self.laws.K * self.laws.phi * self.depth(y, mod))
        return self.gd0 + 0.0 * y

    def P(self, y, mod=np):
        return self.laws.K * self.laws.phi * self.rho_T * self.depth(y, mod)

    def tau_over_depth(self, y):
        """tau(y) / (h - y), smooth up to the surface (numpy)."""
        KphiR = self.laws.K * self.laws.phi * self.rho_T
        if self.kind == "fully_developed":
            return np.full_like(np.asarray(y, float), self.laws.mu_star * KphiR)
        return self.laws.friction(self.gd0, self.P(y), self.rho_T) * KphiR

    def viscosity(self, y) -> np.ndarray:
        """eta = tau/gd of the prescribed flow, tau = tau_over_depth (h - y); 0 at the surface (numpy)."""
        y = np.asarray(y, float)
        tau = self.tau_over_depth(y) * np.clip(self.h - y, 0.0, None)
        gd = self.gd(y)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(tau > 0, tau / np.where(gd > 0, gd, 1.0), 0.0)


def frozen_flow(laws: Laws, st: InletState, kind: str, slip: float, shear_rate: float | None = None,
                slip_fraction: float | None = None) -> PrescribedKinematics:
    """The prescribed flow ``kind`` (fully_developed | uniform_shear) at the well-mixed density of the
    inlet ``st``. ``slip``: the base slip velocity, which a fully developed flow takes; a uniform shear
    takes its slip from ``slip_fraction`` (of the inlet free-surface velocity) and its rate from
    ``shear_rate`` (default: the inlet's mean shear rate)."""
    h0 = st.h0
    yq, wq = st.column_quadrature()
    f_T = [float(np.dot(wq, f(yq)) / h0) for f in st.fractions]
    rho_T = float(laws.rho(f_T))
    if kind == "fully_developed":
        Q, _ = st.fluxes(laws)
        h = bagnold_height(Q, laws, slip, rho_T)
        kin = dict(h=h, slip=slip, C=bagnold_coefficient(laws), Q=Q)
    else:
        u_top = float(st.u(np.array([h0]))[0])
        gd0 = shear_rate if shear_rate is not None else (u_top - float(st.u(np.array([0.0]))[0])) / h0
        ub = (slip_fraction or 0.0) * u_top
        kin = dict(h=h0, slip=ub, gd0=gd0, Q=laws.phi * rho_T * (ub * h0 + 0.5 * gd0 * h0 * h0))
    h = kin["h"]
    f_in = tuple(_on_layer(f, h0, h) for f in st.fractions)
    pk = PrescribedKinematics(kind, laws, rho_T=rho_T, f_inlet=f_in, **kin)
    ys = np.linspace(0.0, h, 4001)
    q = tuple(float(simpson(pk.u(ys) * f(ys), x=ys)) for f in f_in)
    return PrescribedKinematics(kind, laws, rho_T=rho_T, f_inlet=f_in, volume_fluxes=q, **kin)


def _on_layer(f, h0: float, h: float):
    """The inlet profile ``f`` (of y on [0, h0]) mapped onto a layer of height h by xi = y/h."""
    return lambda y: f(np.asarray(y, float) * h0 / h)
