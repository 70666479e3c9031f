"""The species of a mixture: their names, density ratios and which one is the remainder.

A mixture of N species of one size differs only in density (docs/model.md, "Mixtures of N
species"). The lightest species is the reference: densities are in its units (r_1 = 1) and its
fraction is the remainder f_1 = 1 - sum_{i>1} f_i, never solved for, so that sum f_i = 1 holds
exactly. With the lightest as the remainder, a binary [light, heavy] solves for the heavy
fraction, the same unknown, with the same bounds and Newton path, as the ``density_ratio``
shortcut, whose species are named L and H.

The solved species keep the case's order; every list here has the reference first.
"""

from __future__ import annotations

from dataclasses import dataclass

BINARY_NAMES = ("L", "H")  # the species of the density_ratio shortcut


@dataclass(frozen=True)
class Mixture:
    """``names`` and density ``ratios`` r_i = rho_i / rho_1 of every species, the reference (the
    lightest, r = 1) first, then the solved species in the case's order; ``unit``: the reference's
    density as the case writes it (the derivative of a ratio with respect to a density is 1/unit)."""

    names: tuple[str, ...]
    ratios: tuple[float, ...]
    unit: float = 1.0

    def __post_init__(self):
        if len(self.names) != len(self.ratios) or len(self.names) < 2:
            raise ValueError(f"a mixture has at least two species, each with a ratio: {self.names}, {self.ratios}")
        if self.ratios[0] != 1.0 or min(self.ratios) < 1.0:
            raise ValueError(f"the reference (first) species is the lightest, ratio 1: {self.ratios}")

    @classmethod
    def of_densities(cls, names, densities) -> Mixture:
        """The mixture of species ``names`` with ``densities`` (any unit): the first of the lightest is
        the reference, the others keep their order; ratios are densities over the reference's."""
        ref = min(range(len(densities)), key=lambda i: (densities[i], i))
        order = [ref] + [i for i in range(len(names)) if i != ref]
        return cls(tuple(names[i] for i in order), tuple(densities[i] / densities[ref] for i in order),
                   float(densities[ref]))

    @classmethod
    def binary(cls, r: float) -> Mixture:
        """The density_ratio shortcut: light L (reference) and heavy H of ratio r."""
        return cls(BINARY_NAMES, (1.0, float(r)))

    @property
    def solved(self) -> tuple[str, ...]:
        """The species whose fractions are unknowns (all but the reference)."""
        return self.names[1:]

    @property
    def solved_ratios(self) -> tuple[float, ...]:
        return self.ratios[1:]

    @property
    def heaviest(self) -> int:
        """Index of the heaviest species (the last listed of them: a binary's solved one)."""
        return max(range(len(self.ratios)), key=lambda i: (self.ratios[i], i))

    @property
    def is_binary_shortcut(self) -> bool:
        return self.names == BINARY_NAMES

    def groups(self) -> tuple[tuple[int, ...], ...]:
        """The species by density (``density_groups``): what the surface closure treats as one species."""
        return density_groups(self.ratios)


def density_groups(ratios) -> tuple[tuple[int, ...], ...]:
    """The species of density ``ratios`` (every species', the reference first) by density, lightest
    first, those of equal density together (indices, each group in order)."""
    out: dict[float, list[int]] = {}
    for i, r in enumerate(ratios):
        out.setdefault(float(r), []).append(i)
    return tuple(tuple(out[r]) for r in sorted(out))


def ratios_at(targets, r: float) -> tuple[float, ...]:
    """The solved species' density ratios on the way of a continuation in the density contrast, from
    all ones (r = 1) to ``targets`` (r = max(targets)): the heaviest at r itself, every other ratio
    r_i moved in proportion, 1 + (r_i - 1)(r - 1)/(r_max - 1); the targets exactly at r = r_max."""
    targets = tuple(float(t) for t in targets)
    r_max = max(targets, default=1.0)
    if r == r_max or r_max == 1.0:
        return targets
    t = (r - 1.0) / (r_max - 1.0)
    return tuple(r if ri == r_max else 1.0 + (ri - 1.0) * t for ri in targets)


def species_fields(n: int, prefix: str = "f") -> tuple[str, ...]:
    """The names of the unknowns of ``n`` solved species in a discrete problem: f, f2, f3, ... (the
    binary's one is f; none for n = 0)."""
    return ((prefix,) if n > 0 else ()) + tuple(f"{prefix}{k}" for k in range(2, n + 1))
