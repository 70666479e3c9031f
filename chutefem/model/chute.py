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
from .physics import Laws

SCENES = ("flow", "segregation", "coupled")
TRANSPORTS = ("paper", "conservative")


@dataclass(frozen=True)
class ChuteModel:
    """One case's model.

    ``scene``: flow (monodisperse u, h) | segregation (f on the prescribed ``kinematics``) |
    coupled (u, f, h); ``transport``: paper | conservative (docs/model.md); ``laws``: the
    constitutive laws (density ratio 1 in a flow scene); ``inlet``: the inlet data; ``Q``,
    ``Q_H``: the mass and heavy-species mass fluxes the inlet profiles carry (Q_H None without
    an f field); ``length``: the chute length L; ``surface_closure``: how grains cross a moving
    free surface (coupled scene, paper transport), else None."""

    scene: str
    transport: str
    laws: Laws
    inlet: InletState
    Q: float
    Q_H: float | None
    length: float
    kinematics: PrescribedKinematics | None = None
    surface_closure: str | None = None

    def __post_init__(self):
        if self.scene not in SCENES or self.transport not in TRANSPORTS:
            raise ValueError(f"scene {self.scene!r} / transport {self.transport!r}: not one of {SCENES} / {TRANSPORTS}")
        if (self.scene == "segregation") != (self.kinematics is not None):
            raise ValueError("a segregation scene, and only it, has prescribed kinematics")

    @property
    def binary(self) -> bool:
        """The scene has an f field."""
        return self.scene != "flow"
