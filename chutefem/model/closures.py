r"""The discrete closures both solvers use, written once (numpy and UFL where both use them).

Each discretisation (the marching finite volumes, the FEM box scheme) assembles its own
fluxes, but the closed forms below are the same model choices, so they live here:

* ``bernoulli``, ``pair_flux``, ``species_fluxes``: the exponentially fitted
  (Scharfetter-Gummel) upward flux of species i between two points b (below) and t (above).
  Segregation and diffusion of species i are sums over the other species j:
  S_i f_i = sum_j S(r_i - r_j) f_i f_j and D f_i,y = D sum_j (f_j f_i,y - f_i f_j,y), so the flux
  is a sum of pairwise *exclusion* fluxes, each fitted exactly::

      Phi_i = sum_{j != i} Phi_ij,  Phi_ij = k [B(Pe_ij) f_i,b f_j,t - B(-Pe_ij) f_i,t f_j,b],
      B(z) = z / (e^z - 1),  k = D / (h a),  Pe_ij = int_b^t S(r_i - r_j) h / D dxi

  (a: the distance b -> t in xi). For two species this is the binary's exclusion flux of
  f = f_2 with f_1 = 1 - f. Properties (each is why this form was chosen): Phi_ij = -Phi_ji, so
  the fluxes sum to zero and sum f = 1 holds discretely; detailed balance, Phi_ij = 0 exactly
  when ln(f_i/f_j)_t - ln(f_i/f_j)_b = -Pe_ij (the discrete zero-flux equilibrium of the fully
  developed state, for any Pe); monotone (dPhi_ij/df_i,b >= 0, dPhi_ij/df_i,t <= 0) with
  Phi_ij = 0 when the donor of either species is empty, so every f_i stays in [0, 1]; two
  species of equal density exchange by diffusion alone (Pe = 0), which vanishes while their
  ratio is uniform; second order where resolved.
* ``peclet``: Pe from the structure of the singularity instead of a point value:
  S/D = B/(mu P) exactly in physics.Laws (the regularised |gd| cancels), so
  S h/D = B / (mu K phi m(xi)); with mu frozen, Pe = B/(mu K phi) int dxi/m, and each
  discretisation integrates int dxi/m exactly for its own m (the 1/P blow-up of S at
  the free surface is then resolved: a point-value Peclet number of the top face
  stays O(1) under refinement).
* ``surface_traces``: every species' fraction at a receding free surface as the mesh-motion
  flux sees it.
* ``from_top``: int_xi^1 (.) as a reversed cumulative sum (the overburden m).
* ``centres_of_mass``: every species' y_com from the column moments.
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


def pair_flux(fi_lo, fi_hi, fj_lo, fj_hi, k, Pe, mod=np):
    """Upward flux of species i exchanged with species j between a lower and an upper point
    (exclusion Scharfetter-Gummel; Pe = Pe_ij). Phi_ji = -Phi_ij."""
    return k * (bernoulli(Pe, mod) * fi_lo * fj_hi - bernoulli(-Pe, mod) * fi_hi * fj_lo)


def remainder(fractions):
    """The reference species' fraction 1 - sum of the solved ``fractions``, subtracted in order
    (the binary's 1 - f exactly)."""
    rest = 1.0
    for f in fractions:
        rest = rest - f
    return rest


def species_fluxes(f_lo, f_hi, k, pe_of, mod=np):
    """The upward flux of every solved species, Phi_i = sum_{j != i} Phi_ij, between a lower and an
    upper point: ``f_lo``, ``f_hi`` the solved species' fractions there (the reference's is the
    remainder), ``pe_of(i, j)`` the Peclet number Pe_ij of species i, j (0: the reference). Each
    pair is evaluated once and enters both of its species with opposite signs."""
    lo, hi = (remainder(f_lo), *f_lo), (remainder(f_hi), *f_hi)
    n = len(lo)
    out = [None] * n
    for i in range(n):
        for j in range(i + 1, n):
            phi = pair_flux(lo[j], hi[j], lo[i], hi[i], k, pe_of(j, i), mod)  # of the heavier-listed j
            out[j] = phi if out[j] is None else out[j] + phi
            if i > 0:
                out[i] = -phi if out[i] is None else out[i] - phi
    return tuple(out[1:])


def peclet(laws: Laws, mu, log_integral, dr):
    """Pe = int S h/D dxi = B / (mu K phi) * int dxi/m for the density difference dr of a pair
    (B = cos(theta) dr/(6 c b), physics.Laws.exclusion_B); numpy or UFL."""
    return laws.exclusion_B(dr) / (mu * laws.K * laws.phi) * log_integral


def surface_trace(f_top):
    r"""f at the free surface of a binary as the mesh-motion flux sees it: f_N ** p (numpy or UFL).

    S/D ~ 1/P makes the surface value 0 (depleted, f ~ (1 - xi)^A) or 1 (packed):
    heavy grains leave only from a packed top, at the fraction phi of their arrival
    that the layer below fixes (docs/surface-closure.md). The limit does not depend
    on p: the top cell, or control volume, settles
    at f_N = phi^(1/p). p = SURFACE_BLOCKING_EXPONENT = 20 keeps it near the packed
    profile (f_N ~ 0.89 against ~0.09 for p = 1), a small O(dxi) content error: order
    ~1.5 in nxi against 1. t(0) = 0 and t(1) = 1, so f stays in [0, 1] and a uniform
    f = 1 stays uniform (discrete GCL); constant traces 0 or 1 have no bounded solution.
    """
    return f_top**SURFACE_BLOCKING_EXPONENT


def surface_traces(f_top, groups, p: int = SURFACE_BLOCKING_EXPONENT):
    r"""Every solved species' fraction at the free surface as the mesh-motion flux sees it, from the
    top values ``f_top`` of the solved species (numpy or UFL); ``groups``: the species by density,
    lightest first, equal densities together (mixture.Mixture.groups: indices, 0 the reference).

    The binary's closure (``surface_trace``: the heavy species leaves only from a packed top) for
    every split of the mixture into the species lighter than a density and the rest: with F_g the
    fraction of group g and all heavier ones, that rest leaves at the trace T_g = F_g^p (T_1 = 1),
    so group g leaves at T_g - T_{g+1}. A species alone in its group takes that trace; the members
    of a group share it in proportion to their fractions, f_i (T_g - T_{g+1}) / (F_g - F_{g+1}),
    written as f_i times the polynomial sum_k F_g^k F_{g+1}^(p-1-k) (no division). So the traces
    sum to 1, each vanishes with its species (an empty species does not leave) and is 1 for a
    pure one, two species of equal density leave in the ratio of their fractions, and a binary
    gets f_N^p exactly. Returns the traces of the solved species, in order."""
    f = (remainder(f_top), *f_top)
    cumulative, running = [], None
    for g in reversed(groups):  # F_g from the heaviest group down
        part = f[g[0]]
        for i in g[1:]:
            part = part + f[i]
        running = part if running is None else running + part
        cumulative.append(running)
    cumulative.reverse()
    out = [None] * len(f)
    for gi, g in enumerate(groups):
        upper = cumulative[gi + 1] if gi + 1 < len(groups) else None
        if len(g) == 1:
            top = 1.0 if gi == 0 else cumulative[gi] ** p
            out[g[0]] = top if upper is None else top - upper**p
            continue
        lower = 1.0 if gi == 0 else cumulative[gi]
        share = sum(lower**k * upper ** (p - 1 - k) for k in range(p)) if upper is not None else lower ** (p - 1)
        for i in g:
            out[i] = f[i] * share
    return tuple(out[1:])


def from_top(increments):
    """Sums of ``increments`` from each entry to the top (last axis): int_xi^1 as a
    reversed cumulative sum, e.g. the overburden m from rho dxi per cell."""
    return np.cumsum(increments[..., ::-1], axis=-1)[..., ::-1]


def centres_of_mass(h, f_means, xif_means) -> tuple:
    """The centres of mass of every solved species and then of the reference (the remainder) in a
    column of height h, from f_means = int_0^1 f_i dxi and xif_means = int_0^1 xi f_i dxi of the
    solved species: h X_i / F_i, and h (1/2 - sum X) / (1 - sum F) (the binary's (y_com,H, y_com,L))."""
    rest_x, rest_f = 0.5, 1.0
    for x, f in zip(xif_means, f_means):
        rest_x, rest_f = rest_x - x, rest_f - f
    return (*(h * x / f for x, f in zip(xif_means, f_means)), h * rest_x / rest_f)
