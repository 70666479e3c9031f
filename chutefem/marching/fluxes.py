r"""Face fluxes of the column equations. Complex-safe (no abs, no branches on
complex values): the Jacobian is built by complex-step differentiation.

Shear stress at a face: tau = mu(I) P gd/|gd|_r from ``physics.Laws`` with
gd = (u_{j+1} - u_j) / (h (xi_{j+1} - xi_j)), P = K phi h m_face exact for
piecewise-constant rho (m_face is the discrete overburden), rho_face the mean of
the two cells.

Segregation + diffusion (upward heavy volume flux through a face, in the
xi-equation u (f_x - xi h'/h f_xi) = -(1/h) dPhi/dxi)::

    Phi = -[S f (1 - f) + (D/h) f_xi]

is discretised with an exponentially fitted flux of Scharfetter-Gummel type
written for an *exclusion* (f (1 - f)) drift:

    Phi_{j+1/2} = k [ B(Pe) f_j (1 - f_{j+1}) - B(-Pe) f_{j+1} (1 - f_j) ],
    k = D_face / (h dface),  B(z) = z / (e^z - 1),
    Pe = int_{xi_j}^{xi_{j+1}} S h / D dxi.

Properties (each is why this form was chosen):

* detailed balance: Phi = 0 exactly when logit f_{j+1} - logit f_j = -Pe, the
  discrete zero-flux equilibrium of the fully developed state, for any Pe;
* monotone (dPhi/df_j >= 0, dPhi/df_{j+1} <= 0) and Phi vanishes when the
  donor of either species is empty, so f stays in [0, 1];
* second-order consistent where resolved: Phi = -S fm(1-fm) - (D/h) f_xi +
  O(dxi^2) (expand with fm the face value: the error is
  -S delta^2/4 - (D/h) f_xi (Pe^2/12)).

The Peclet integral uses the structure of the singularity instead of a
face value: S/D = B/(mu P) exactly in physics.Laws (the regularised |gd|
cancels), so S h/D = B / (mu K phi m(xi)) with m piecewise linear in xi;
with mu frozen at the face, int dxi/m is integrated exactly (logarithms).
This resolves the 1/P blow-up of S near the free surface, where the face-value
Peclet number of the top face stays O(1) under refinement.
"""

from __future__ import annotations

import numpy as np

from ..model.physics import Laws


def bernoulli(z):
    """B(z) = z / (e^z - 1), B(0) = 1; smooth, complex-safe, overflow-safe."""
    z = np.asarray(z)
    small = np.abs(z.real) < 1e-5
    zs = np.where(small, 1.0, z)  # avoid 0/0 in the unused branch
    with np.errstate(over="ignore", invalid="ignore"):
        big = zs / np.expm1(np.where(zs.real > 700, 700.0, zs.real) + 1j * zs.imag) if np.iscomplexobj(zs) \
            else zs / np.expm1(np.minimum(zs, 700.0))
    return np.where(small, 1.0 - 0.5 * z + z * z / 12.0, big)


def overburden_log_integral(m_face, rho_lo, rho_hi, dxi_lo, dxi_hi):
    r"""int from the centre below to the centre above the face of dxi / m(xi).

    m(xi) is linear in each cell with slope -rho; m_face is its value at the
    face. Below: (1/rho_lo) ln(1 + rho_lo dxi_lo/(2 m_face)); above:
    -(1/rho_hi) ln(1 - rho_hi dxi_hi/(2 m_face)) (m at the centre above is
    positive as long as the overburden equations hold).
    """
    return (np.log1p(0.5 * rho_lo * dxi_lo / m_face) / rho_lo
            - np.log1p(-0.5 * rho_hi * dxi_hi / m_face) / rho_hi)


def peclet(laws: Laws, mu_face, log_integral):
    """Pe = int S h/D dxi = B / (mu K phi) * int dxi/m (B = cos(r-1)/(6 c b))."""
    return laws.B / (mu_face * laws.K * laws.phi) * log_integral


def species_flux(f_lo, f_hi, k, Pe):
    """Upward heavy flux through a face (exclusion Scharfetter-Gummel)."""
    return k * (bernoulli(Pe) * f_lo * (1.0 - f_hi) - bernoulli(-Pe) * f_hi * (1.0 - f_lo))
