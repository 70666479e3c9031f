r"""The marching column's face quantities for the segregation-diffusion flux.

The upward heavy volume flux through a face, in the xi-equation
u (f_x - xi h'/h f_xi) = -(1/h) dPhi/dxi, Phi = -[S f (1 - f) + (D/h) f_xi], is the
exclusion Scharfetter-Gummel flux of model/closures.py between the two cell centres
either side of the face::

    Phi_{j+1/2} = k [ B(Pe) f_j (1 - f_{j+1}) - B(-Pe) f_{j+1} (1 - f_j) ],
    k = D_face / (h dface),  Pe = B / (mu_face K phi) int_{xi_j}^{xi_{j+1}} dxi / m.

What is the marching's own is the integral int dxi/m with m the discrete overburden,
linear in each cell with slope -rho (piecewise-constant rho): integrated exactly
(logarithms), below. Complex-safe (no abs, no branches on complex values): the
Jacobian is built by complex-step differentiation.
"""

from __future__ import annotations

import numpy as np


def overburden_log_integral(m_face, rho_lo, rho_hi, dxi_lo, dxi_hi):
    r"""int from the centre below to the centre above the face of dxi / m(xi).

    m(xi) is linear in each cell with slope -rho; m_face is its value at the
    face. Below: (1/rho_lo) ln(1 + rho_lo dxi_lo/(2 m_face)); above:
    -(1/rho_hi) ln(1 - rho_hi dxi_hi/(2 m_face)) (m at the centre above is
    positive as long as the overburden equations hold).
    """
    return (np.log1p(0.5 * rho_lo * dxi_lo / m_face) / rho_lo
            - np.log1p(-0.5 * rho_hi * dxi_hi / m_face) / rho_hi)
