"""Prescribed kinematics of a segregation scene (MODEL.md, Scenes).

The flow is frozen: u, gd, P and eta come from the prescribed flow at the
well-mixed density rho(f_T) (f_T: depth average of the inlet heavy fraction),
so segregation does not feed back. The inlet f profile is mapped onto the
prescribed layer by xi = y/h.

- ``fully_developed``: the Bagnold state carrying the inlet's mass flux Q at
  density rho(f_T); h = h_inf (the paper's "without intercoupling" runs).
- ``uniform_shear``: u = u_b + gd0 y on h = h0, u_b = slip_fraction times the
  inlet free-surface velocity u0(h0), gd0 = shear_rate (default: the inlet's
  mean shear rate (u0(h0) - u0(0))/h0); the paper's basal-slip experiments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .config import Case
from .inlet import inlet_fluxes, inlet_state
from .limits import bagnold_height, bagnold_velocity

Fn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PrescribedKinematics:
    kind: str
    h: float
    rho_T: float
    u: Fn
    gd: Fn
    P: Fn
    tau_over_depth: Fn  # tau(y) / (h - y): smooth up to the surface
    f_inlet: Fn  # f at x = 0 on the prescribed column, as a function of y
    Q: float  # mass flux of the prescribed flow at density rho_T
    heavy_volume_flux: float  # int u f dy at the inlet: conserved exactly

    def eta(self, y):
        return self.tau_over_depth(y) * (self.h - np.asarray(y, float)) / self.gd(y)


def prescribed_flow(case: Case) -> PrescribedKinematics:
    laws = case.laws()
    st = inlet_state(case)
    h0 = st.h0
    yq, wq = st.column_quadrature()
    f_T = float(np.dot(wq, st.f(yq)) / h0)
    rho_T = float(laws.rho(f_T))
    KphiR = laws.K * laws.phi * rho_T
    I_star = laws.rheology.inverse(laws.mu_star)
    spec = case.flow
    if spec.kind == "fully_developed":
        Q, _ = inlet_fluxes(case)
        slip = case.base.slip_velocity
        h = bagnold_height(Q, laws, slip, rho_T)
        u = lambda y: bagnold_velocity(y, h, laws, slip)  # noqa: E731
        gd = lambda y: I_star * np.sqrt(laws.K * laws.phi * np.clip(h - np.asarray(y, float), 0, None))  # noqa: E731
        tod = lambda y: np.full_like(np.asarray(y, float), laws.mu_star * KphiR)  # noqa: E731
    else:
        h = h0
        u_top = float(st.u(np.array([h0]))[0])
        gd0 = spec.shear_rate if spec.shear_rate is not None else (u_top - float(st.u(np.array([0.0]))[0])) / h0
        ub = (spec.slip_fraction or 0.0) * u_top
        u = lambda y: ub + gd0 * np.asarray(y, float)  # noqa: E731
        gd = lambda y: np.full_like(np.asarray(y, float), gd0)  # noqa: E731

        def tod(y):
            P = KphiR * np.clip(h - np.asarray(y, float), 0, None)
            return laws.friction(gd0, P, rho_T) * KphiR

        Q = laws.phi * rho_T * (ub * h + 0.5 * gd0 * h * h)
    P = lambda y: KphiR * np.clip(h - np.asarray(y, float), 0, None)  # noqa: E731
    f_in = lambda y: st.f(np.asarray(y, float) * h0 / h)  # noqa: E731
    ys = np.linspace(0.0, h, 4001)
    from scipy.integrate import simpson

    qh = float(simpson(u(ys) * f_in(ys), x=ys))
    return PrescribedKinematics(spec.kind, h, rho_T, u, gd, P, tod, f_in, Q, qh)
