r"""The monodisperse fully developed column in closed form (Bagnold), at uniform density rho.

Far downstream tau/P = mu* at every depth, so I = I* and gd = I* sqrt(P/rho),
P = K phi rho (h - y); integrated from the base:

    u(y) = u_b + C [h^1.5 - (h - y)^1.5],  C = (2/3) I* sqrt(K phi),
    Q    = phi rho [u_b h + (3/5) C h^2.5].

Shared by limits.py (the far field of a flow) and kinematics.py (the frozen
fully developed flow of a segregation scene), so neither imports the other.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .physics import Laws


def bagnold_coefficient(laws: Laws) -> float:
    """C in u = u_b + C [h^1.5 - (h-y)^1.5]: (2/3) I* sqrt(K phi)."""
    return (2.0 / 3.0) * laws.rheology.inverse(laws.mu_star) * math.sqrt(laws.K * laws.phi)


def bagnold_velocity(y, h: float, laws: Laws, slip: float = 0.0):
    y = np.asarray(y, dtype=float)
    return slip + bagnold_coefficient(laws) * (h**1.5 - np.clip(h - y, 0.0, None) ** 1.5)


def bagnold_flux(h: float, laws: Laws, slip: float = 0.0, rho: float = 1.0) -> float:
    return laws.phi * rho * (slip * h + 0.6 * bagnold_coefficient(laws) * h**2.5)


def bagnold_height(Q: float, laws: Laws, slip: float = 0.0, rho: float = 1.0) -> float:
    """h_inf with bagnold_flux(h_inf) = Q; closed form without slip."""
    h_noslip = (Q / (0.6 * laws.phi * rho * bagnold_coefficient(laws))) ** 0.4
    if slip == 0.0:
        return h_noslip
    return brentq(lambda h: bagnold_flux(h, laws, slip, rho) - Q, 1e-12, h_noslip, xtol=1e-14, rtol=1e-15)
