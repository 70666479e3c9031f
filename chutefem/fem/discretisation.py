"""The discrete choices of one FEM problem, and what follows from them alone (numpy only).

A :class:`Discretisation` is passed whole to every function that depends on a choice: the
components of the blocked unknown, the quadrature rules of the column integrals, and the
species unknowns' relation to their fractions (logit f, or f itself).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import quadrature as rules
from ..model.mixture import species_fields
from ..model.physics import expit, logit

F_CLIP = 1e-12  # data f is clipped to [F_CLIP, 1 - F_CLIP] for its logit


@dataclass(frozen=True)
class Discretisation:
    """``scene`` flow | segregation | coupled; ``transport`` paper | conservative; ``scheme``: the
    species equation across the layer, box (finite volumes in xi, fem/box.py) | galerkin (logit
    Galerkin); ``degree``: of the Lagrange fields; ``supg``; ``species_x``: the box scheme along x,
    euler | galerkin; ``species_unknown``: g (logit f) | f (f itself, the box scheme's default);
    ``n_species``: the number of solved species (N - 1 of a mixture of N; the logit-Galerkin scheme
    and the logit unknown take one)."""

    scene: str
    transport: str = "paper"
    scheme: str = "galerkin"
    degree: int = 1
    supg: bool = False
    species_x: str = "galerkin"
    species_unknown: str = "g"
    n_species: int = 1

    def __post_init__(self):
        if self.n_species > 1 and (self.scheme != "box" or self.species_unknown != "f"):
            raise ValueError("more than one solved species needs the box scheme with f itself as the unknown")

    @classmethod
    def of_case(cls, case) -> Discretisation:
        n = case.numerics
        box = case.species_scheme == "box"
        unknown = "f" if box and n.species_unknown == "fraction" else "g"
        mixture = case.mixture()
        return cls(case.scene, case.model.transport, case.species_scheme, n.degree, n.supg,
                   n.species_x if box else "galerkin", unknown, len(mixture.solved) if mixture is not None else 1)

    @property
    def box(self) -> bool:
        return self.scheme == "box"

    @property
    def conservative(self) -> bool:
        return self.transport == "conservative"

    @property
    def has_h(self) -> bool:
        """The layer height is an unknown (not in a segregation scene's prescribed flow)."""
        return self.scene != "segregation"

    @property
    def components(self) -> tuple[str, ...]:
        """Names of the blocked unknown's components: flow (u, h), coupled (u, species..., m, h),
        segregation (species...), the species unknowns named after ``species_unknown`` (f, f2, f3,
        ... or g: mixture.species_fields); the conservative transport adds om = W as a field (not in
        a segregation scene, whose prescribed flow is x-independent: W = 0), and with the box scheme
        also omf, W on the control volumes' faces (box.continuity)."""
        sp = species_fields(self.n_species, self.species_unknown)
        base = {"flow": ("u", "h"), "coupled": ("u", *sp, "m", "h"), "segregation": sp}[self.scene]
        if self.conservative and self.scene != "segregation":
            faces = ("omf",) if self.box and self.scene == "coupled" else ()
            return base[:-1] + ("om",) + faces + ("h",)
        return base

    @property
    def species(self) -> tuple[str, ...]:
        """The species unknowns' component names, one per solved species (() without species)."""
        return species_fields(self.n_species, self.species_unknown) if self.scene != "flow" else ()

    # -- quadrature -----------------------------------------------------------------------
    @property
    def volume_degree(self) -> int:
        """Quadrature degree of the volume terms: exact for the polynomial parts, 2k + 2."""
        return 2 * self.degree + 2

    @property
    def column_points(self) -> int:
        """Gauss points in xi of the column rule: as many as the volume rule has (basix takes
        (q + 2) // 2 Gauss-Jacobi points per direction for degree q), so that the column integrals
        the constraint and the diagnostics use see what the transport terms see."""
        return (self.volume_degree + 2) // 2

    def column_xi_rule(self):
        """The column rule in xi: Gauss, as many points as the volume rule has; the box scheme's
        nodal rule with the conservative transport (its continuity balances the control volumes,
        so the volume flux it conserves is the nodal one: box.continuity)."""
        if self.box and self.conservative:
            return rules.LOBATTO2
        return rules.gauss(self.column_points)

    def species_xi_rule(self):
        """The rule in xi of the column integrals of f (the heavy part of the flux constraint,
        heavy flux, y_com): the box scheme's own, nodal (its control-volume contents, which it
        transports and, in a segregation scene, conserves exactly), else the column rule's."""
        return rules.LOBATTO2 if self.box else self.column_xi_rule()

    def column_rule(self, n_gauss: int | None = None):
        """Reference-cell rule: Gauss-Lobatto in x (at the Lagrange nodes), Gauss in xi. With it a
        form tested by a column function reduces to its column integral at each node column
        exactly (the Lagrange basis is Kronecker at the points)."""
        xi_rule = rules.gauss(n_gauss) if n_gauss is not None else self.column_xi_rule()
        return rules.tensor(rules.lagrange_nodes(self.degree), xi_rule)

    # -- the species unknown --------------------------------------------------------------
    def species_values(self, f):
        """Nodal values of the species unknown for data f: logit f (f clipped to [F_CLIP,
        1 - F_CLIP]) or f itself."""
        return species_values(f, self.species_unknown)

    def species_derivative(self, f):
        """d species_values / df."""
        return species_derivative(f, self.species_unknown)

    def fraction_of(self, values):
        """f from nodal values of the species unknown (numpy; complex-safe)."""
        return fraction_of(values, self.species_unknown)


def clipped_logit(f):
    """logit f with f clipped to [F_CLIP, 1 - F_CLIP]: the unknown g of data f in [0, 1]."""
    return logit(np.clip(f, F_CLIP, 1.0 - F_CLIP))


def species_values(f, unknown: str):
    """Nodal values of the species unknown ``unknown`` (g = logit f, or f itself) for data f."""
    return clipped_logit(f) if unknown == "g" else np.asarray(f, dtype=float)


def species_derivative(f, unknown: str):
    """d species_values / df: 1/(f (1 - f)) inside the clip (0 where f is clipped), or 1."""
    f = np.asarray(f, float)
    if unknown != "g":
        return np.ones_like(f)
    inside = (f > F_CLIP) & (f < 1.0 - F_CLIP)
    return np.where(inside, 1.0 / np.where(inside, f * (1.0 - f), 1.0), 0.0)


def fraction_of(values, unknown: str):
    """f from nodal values of the species unknown (numpy; complex-safe: a complex step passes)."""
    return expit(values) if unknown == "g" else np.asarray(values)
