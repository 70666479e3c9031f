r"""The discrete closures both solvers use, written once (numpy and UFL where both use them).

Each discretisation (the marching finite volumes, the FEM box scheme) assembles its own
fluxes, but the closed forms below are the same model choices, so they live here:

* ``bernoulli``, ``exclusion_flux``: the exponentially fitted (Scharfetter-Gummel)
  upward heavy flux between two points b (below) and t (above) for an *exclusion*
  drift f (1 - f)::

      Phi = k [B(Pe) f_b (1 - f_t) - B(-Pe) f_t (1 - f_b)],  B(z) = z / (e^z - 1),
      k = D / (h a),  Pe = int_b^t S h / D dxi   (a: the distance b -> t in xi).

  Properties (each is why this form was chosen): detailed balance, Phi = 0 exactly
  when logit f_t - logit f_b = -Pe (the discrete zero-flux equilibrium of the fully
  developed state, for any Pe); monotone (dPhi/df_b >= 0, dPhi/df_t <= 0) with
  Phi = 0 when the donor of either species is empty, so f stays in [0, 1]; second
  order where resolved: Phi = -S fm (1 - fm) - (D/h) f_xi + O(a^2).
* ``peclet``: Pe from the structure of the singularity instead of a point value:
  S/D = B/(mu P) exactly in physics.Laws (the regularised |gd| cancels), so
  S h/D = B / (mu K phi m(xi)); with mu frozen, Pe = B/(mu K phi) int dxi/m, and each
  discretisation integrates int dxi/m exactly for its own m (the 1/P blow-up of S at
  the free surface is then resolved: a point-value Peclet number of the top face
  stays O(1) under refinement).
* ``surface_trace``: f at a receding free surface as the mesh-motion flux sees it.
* ``from_top``: int_xi^1 (.) as a reversed cumulative sum (the overburden m).
* ``centres_of_mass``: y_com,H and y_com,L from the column moments.
"""

from __future__ import annotations

import numpy as np

from .physics import Laws

SURFACE_BLOCKING_EXPONENT = 20  # p of the surface trace f_N^p (surface_trace)


def bernoulli(z, mod=np):
    """B(z) = z / (e^z - 1), B(0) = 1 by its series near 0.

    numpy: complex-safe (the marching Jacobian is a complex step) and overflow-safe
    (e^z capped at e^700). UFL (``mod=ufl``): written with e^{-|z|} only, because FFCx
    evaluates both branches of a conditional."""
    if mod is np:
        return _bernoulli_numpy(z)
    e = mod.exp(-abs(z))
    big = mod.conditional(mod.gt(z, 0.0), z * e / (1.0 - e), z / (e - 1.0))
    return mod.conditional(mod.lt(abs(z), 1e-4), 1.0 - 0.5 * z + z * z / 12.0, big)


def _bernoulli_numpy(z):
    z = np.asarray(z)
    small = np.abs(z.real) < 1e-5
    zs = np.where(small, 1.0, z)  # avoid 0/0 in the unused branch
    with np.errstate(over="ignore", invalid="ignore"):
        big = zs / np.expm1(np.where(zs.real > 700, 700.0, zs.real) + 1j * zs.imag) if np.iscomplexobj(zs) \
            else zs / np.expm1(np.minimum(zs, 700.0))
    return np.where(small, 1.0 - 0.5 * z + z * z / 12.0, big)


def exclusion_flux(f_lo, f_hi, k, Pe, mod=np):
    """Upward heavy flux between a lower and an upper point (exclusion Scharfetter-Gummel)."""
    return k * (bernoulli(Pe, mod) * f_lo * (1.0 - f_hi) - bernoulli(-Pe, mod) * f_hi * (1.0 - f_lo))


def peclet(laws: Laws, mu, log_integral):
    """Pe = int S h/D dxi = B / (mu K phi) * int dxi/m (B = cos(r-1)/(6 c b)); numpy or UFL."""
    return laws.B / (mu * laws.K * laws.phi) * log_integral


def surface_trace(f_top):
    r"""f at the free surface as the mesh-motion flux sees it: f_N ** p (numpy or UFL).

    S/D ~ 1/P makes the surface value 0 (depleted, f ~ (1 - xi)^A) or 1 (packed):
    heavy grains leave only from a packed top, at the fraction phi of their arrival
    that the layer below fixes (docs/surface-closure.md). The limit does not depend
    on p (marching: p = 1 .. 80 measured): the top cell, or control volume, settles
    at f_N = phi^(1/p). p = SURFACE_BLOCKING_EXPONENT = 20 keeps it near the packed
    profile (f_N ~ 0.89 against ~0.09 for p = 1), a small O(dxi) content error: order
    ~1.5 in nxi against 1. t(0) = 0 and t(1) = 1, so f stays in [0, 1] and a uniform
    f = 1 stays uniform (discrete GCL); constant traces 0 or 1 have no bounded solution.
    """
    return f_top**SURFACE_BLOCKING_EXPONENT


def from_top(increments):
    """Sums of ``increments`` from each entry to the top (last axis): int_xi^1 as a
    reversed cumulative sum, e.g. the overburden m from rho dxi per cell."""
    return np.cumsum(increments[..., ::-1], axis=-1)[..., ::-1]


def centres_of_mass(h, f_mean, xif_mean):
    """(y_com,H, y_com,L) of a column of height h from f_mean = int_0^1 f dxi and
    xif_mean = int_0^1 xi f dxi: h X/F and h (1/2 - X)/(1 - F)."""
    return h * xif_mean / f_mean, h * (0.5 - xif_mean) / (1.0 - f_mean)
