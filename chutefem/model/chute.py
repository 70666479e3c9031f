"""The model of one case, frozen: what both solvers and the summary read.

A :class:`ChuteModel` is built once per run from a validated case (chutefem/case_model.py,
the one place that reads the schema for the physics) and handed to the solvers and the
summary, so that the laws, the inlet data (inlet tables read once), the fluxes they carry
and a segregation scene's prescribed flow are computed once and agree everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

from .inlet import InletState
from .kinematics import PrescribedKinematics
from .mixture import Mixture
from .physics import Laws

SCENES = ("flow", "segregation", "coupled")
TRANSPORTS = ("paper", "conservative")


@dataclass(frozen=True)
class ChuteModel:
    """One case's model.

    ``scene``: flow (monodisperse u, h) | segregation (f on the prescribed ``kinematics``) |
    coupled (u, f_i, h); ``transport``: paper | conservative (docs/model.md); ``laws``: the
    constitutive laws (no species in a flow scene); ``mixture``: the species (None in a flow
    scene), whose solved species' ratios are the laws'; ``inlet``: the inlet data; ``Q``,
    ``Q_species``: the mass flux and the solved species' mass fluxes the inlet profiles carry
    (Q_species None without species); ``length``: the chute length L; ``surface_closure``: how
    grains cross a moving free surface (coupled scene, paper transport), else None."""

    scene: str
    transport: str
    laws: Laws
    inlet: InletState
    Q: float
    Q_species: tuple[float, ...] | None
    length: float
    mixture: Mixture | None = None
    kinematics: PrescribedKinematics | None = None
    surface_closure: str | None = None

    def __post_init__(self):
        if self.scene not in SCENES or self.transport not in TRANSPORTS:
            raise ValueError(f"scene {self.scene!r} / transport {self.transport!r}: not one of {SCENES} / {TRANSPORTS}")
        if (self.scene == "segregation") != (self.kinematics is not None):
            raise ValueError("a segregation scene, and only it, has prescribed kinematics")
        if (self.scene == "flow") != (self.mixture is None):
            raise ValueError("every scene but flow, and only they, have species")
        if self.mixture is not None and tuple(self.laws.ratios) != self.mixture.solved_ratios:
            raise ValueError(f"the laws' density ratios {self.laws.ratios} are not the mixture's "
                             f"{self.mixture.solved_ratios}")

    @property
    def has_species(self) -> bool:
        """The scene has species (fraction fields)."""
        return self.scene != "flow"

    @property
    def n_solved(self) -> int:
        """The number of species whose fractions are unknowns (N - 1; 0 in a flow scene)."""
        return 0 if self.mixture is None else len(self.mixture.solved)
