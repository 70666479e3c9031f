"""The closures of a mixture of N species (model/closures.py, model/mixture.py): each property the
pairwise exclusion flux and the nested surface trace were chosen for, checked directly."""

import numpy as np
import pytest

from chutefem.model.closures import bernoulli, pair_flux, remainder, species_fluxes, surface_traces
from chutefem.model.mixture import Mixture, density_groups, ratios_at

RNG = np.random.default_rng(29)


def random_fractions(n_solved: int, size: int) -> tuple:
    """Fractions of n_solved + 1 species at ``size`` points, every one in (0, 1), summing to 1."""
    w = RNG.uniform(0.05, 1.0, (n_solved + 1, size))
    f = w / w.sum(axis=0)
    return tuple(f[1:])


def all_fluxes(f_lo, f_hi, k, pe):
    """Every species' flux, the reference's from its pairs (the same pair_flux, with Pe_0j = -Pe_j0)."""
    solved = species_fluxes(f_lo, f_hi, k, pe)
    lo, hi = (remainder(f_lo), *f_lo), (remainder(f_hi), *f_hi)
    ref = sum(pair_flux(lo[0], hi[0], lo[j], hi[j], k, -pe(j, 0)) for j in range(1, len(lo)))
    return (ref, *solved)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_pairwise_fluxes_sum_to_zero_and_are_antisymmetric(n, figures):
    """The pair fluxes are antisymmetric, Phi_ij = -Phi_ji, and every species' fluxes sum to zero, so that
    sum f = 1 holds discretely (random fractions, Peclet numbers and conductances)."""
    ratios = (1.0, *np.sort(RNG.uniform(1.0, 4.0, n)))
    unit_pe = RNG.uniform(-3.0, 8.0, 50)
    pe = lambda i, j: (ratios[i] - ratios[j]) * unit_pe
    f_lo, f_hi = random_fractions(n, 50), random_fractions(n, 50)
    k = RNG.uniform(0.1, 2.0, 50)
    total = sum(all_fluxes(f_lo, f_hi, k, pe))
    figures.roundoff("max |sum of every species' flux|", np.abs(total).max(), 1e-14)
    lo, hi = (remainder(f_lo), *f_lo), (remainder(f_hi), *f_hi)
    asym = max(np.abs(pair_flux(lo[i], hi[i], lo[j], hi[j], k, pe(i, j))
                      + pair_flux(lo[j], hi[j], lo[i], hi[i], k, pe(j, i))).max()
               for i in range(n + 1) for j in range(n + 1) if i != j)
    figures.roundoff("max |Phi_ij + Phi_ji|", asym, 1e-14)


def test_two_species_is_the_binary_exclusion_flux_bit_for_bit(figures):
    """For N = 2 the pair sum is k [B(Pe) f_b (1 - f_t) - B(-Pe) f_t (1 - f_b)] itself (the binary's)."""
    f_lo, f_hi = RNG.uniform(0, 1, 40), RNG.uniform(0, 1, 40)
    Pe, k = RNG.uniform(-5, 40, 40), RNG.uniform(0.1, 3, 40)
    (phi,) = species_fluxes((f_lo,), (f_hi,), k, lambda i, j: Pe)
    binary = k * (bernoulli(Pe) * f_lo * (1.0 - f_hi) - bernoulli(-Pe) * f_hi * (1.0 - f_lo))
    figures.roundoff("max |pair sum - binary flux|", np.abs(phi - binary).max(), 0.0, "identical (bit for bit)")


@pytest.mark.parametrize("n", [2, 3, 4])
def test_discrete_equilibrium_has_zero_flux_for_any_peclet(n, figures):
    """ln(f_i/f_j)_t - ln(f_i/f_j)_b = -Pe_ij for every pair: the fully developed state's discrete form."""
    ratios = (1.0, *np.sort(RNG.uniform(1.0, 5.0, n)))
    unit_pe = np.array([0.0, 0.2, 3.0, 30.0])
    pe = lambda i, j: (ratios[i] - ratios[j]) * unit_pe
    f_lo = random_fractions(n, 4)
    w = np.array([remainder(f_lo), *f_lo]) * np.exp(-np.outer(ratios, unit_pe))  # f_t ~ f_b exp(-r Pe_unit)
    f_hi = tuple(w[1:] / w.sum(axis=0))
    figures.roundoff("max |flux| at the discrete equilibrium, Pe_unit 0 .. 30",
                     max(np.abs(p).max() for p in all_fluxes(f_lo, f_hi, 1.0, pe)))


def test_empty_donor_gives_nothing(figures):
    """Monotone: a species absent below sends nothing up, absent above sends nothing down, so every
    f_i stays in [0, 1]."""
    ratios = (1.0, 1.6, 3.1)
    pe = lambda i, j: (ratios[i] - ratios[j]) * np.linspace(-2.0, 20.0, 30)
    f_lo, f_hi = random_fractions(2, 30), random_fractions(2, 30)
    wrong = []  # the flux of a species out of the cell where it is absent: none
    for s in range(2):
        lo = tuple(np.zeros(30) if t == s else f_lo[t] for t in range(2))
        hi = tuple(np.zeros(30) if t == s else f_hi[t] for t in range(2))
        wrong += [species_fluxes(lo, f_hi, 1.0, pe)[s].max(), -species_fluxes(f_lo, hi, 1.0, pe)[s].min()]
    figures.roundoff("largest flux out of an empty donor", max(wrong), 0.0, "≤ 0 (sign)")


def test_equal_densities_exchange_by_diffusion_only(figures):
    """Two species of equal density: no flux between them while their ratio is uniform, and together
    they carry the binary's flux of their summed fraction."""
    ratios = (1.0, 2.0, 2.0)
    unit = np.linspace(0.0, 10.0, 25)
    pe = lambda i, j: (ratios[i] - ratios[j]) * unit
    heavy_lo, heavy_hi = RNG.uniform(0.05, 0.9, 25), RNG.uniform(0.05, 0.9, 25)
    c = 0.6  # f_A / (f_A + f_B) everywhere
    fA, fB = species_fluxes((c * heavy_lo, (1 - c) * heavy_lo), (c * heavy_hi, (1 - c) * heavy_hi), 0.7, pe)
    (binary,) = species_fluxes((heavy_lo,), (heavy_hi,), 0.7, lambda i, j: unit)
    figures.roundoff("max |Phi_A + Phi_B - binary| / max |binary|",
                     np.abs(fA + fB - binary).max() / np.abs(binary).max(), 1e-14)
    figures.roundoff("max |Phi_A / (Phi_A + Phi_B) - 0.6|", np.abs(fA / (fA + fB) - c).max())


def test_surface_traces(figures):
    """The nested packed-top closure: the solved species' traces sum to at most 1 (the reference leaves
    with the rest, never a negative amount), a binary gets f^20
    bit for bit, an absent species none, a pure one 1, equal densities in proportion to their fractions,
    and all of them in [0, 1]."""
    f = RNG.uniform(0, 1, 60)
    figures.roundoff("binary: max |trace - f^20|", np.abs(surface_traces((f,), ((0,), (1,)))[0] - f**20).max(), 0.0,
                     "identical (bit for bit)")
    worst = {"range": 0.0, "sum": 0.0, "pure": 0.0, "proportion": 0.0}
    for ratios in [(1.0, 1.6, 3.1), (1.0, 2.0, 2.0), (1.0, 1.0, 2.0), (1.0, 3.0, 1.5, 2.2), (1.0, 1.0, 1.0)]:
        groups = density_groups(ratios)
        top = random_fractions(len(ratios) - 1, 60)
        t = surface_traces(top, groups)
        worst["range"] = max(worst["range"], *(max(-v.min(), v.max() - 1.0) for v in t))
        worst["sum"] = max(worst["sum"], (sum(t) - 1.0).max())
        for s in range(len(top)):  # absent: no trace; pure: all of it
            absent = tuple(np.zeros(60) if i == s else top[i] for i in range(len(top)))
            assert (surface_traces(absent, groups)[s] == 0.0).all()
            pure = tuple(np.full(60, 1.0 if i == s else 0.0) for i in range(len(top)))
            worst["pure"] = max(worst["pure"], np.abs(surface_traces(pure, groups)[s] - 1.0).max())
        for g in groups:  # equal densities: in proportion to the fractions
            members = [i for i in g if i > 0]
            for a, b in zip(members, members[1:]):
                ratio = (t[a - 1] / t[b - 1]) / (top[a - 1] / top[b - 1]) - 1.0
                worst["proportion"] = max(worst["proportion"], np.abs(ratio).max())
    figures.roundoff("largest excursion of a trace out of [0, 1]", max(worst["range"], 0.0), 0.0, "≤ 0")
    figures.roundoff("largest sum of the traces above 1", max(worst["sum"], 0.0), 1e-14)
    figures.roundoff("a pure species' trace: max |t - 1|", worst["pure"], 1e-14)
    figures.roundoff("equal densities: traces in proportion (relative)", worst["proportion"])


def test_mixture_orders_the_species_with_the_lightest_as_reference():
    m = Mixture.of_densities(["steel", "glass", "alumina"], [7800.0, 2500.0, 4000.0])
    assert m.names == ("glass", "steel", "alumina") and m.ratios == (1.0, 3.12, 1.6) and m.unit == 2500.0
    assert m.heaviest == 1 and m.groups() == ((0,), (2,), (1,))
    assert Mixture.binary(2.0) == Mixture(("L", "H"), (1.0, 2.0))
    # the continuation in the density contrast: the heaviest at r, the others in proportion, the targets exactly
    assert ratios_at((1.6, 3.1), 3.1) == (1.6, 3.1)
    assert ratios_at((1.6, 3.1), 2.05) == pytest.approx((1.3, 2.05), rel=1e-15)
    assert ratios_at((2.0,), 1.5) == (1.5,)
