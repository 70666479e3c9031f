"""The result of a solve, whichever method: what every solver returns and a run folder holds.

Case in (schema.py), Solution out: the two contracts between the layers. A solver
(``fem``, ``marching``, ``baseline``) returns a :class:`Solution` on its own grid;
``runs/folder.py`` turns it into a run folder (summary.json, profiles.csv, fields.npz
and the method's field file) and reads a folder back into one, so that compare,
study, sweep and the post-processing scripts read results one way. The type lives
beside schema.py rather than in runs/ because the solvers build it: were it defined
in the layer above them, fem/ and marching/ would import runs/.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .model.chute import ChuteModel
from .model.closures import centres_of_mass, remainder
from .schema import Case

PROFILE_COLUMNS = ("x", "h", "v_avg", "ycom_H", "ycom_L", "dycom", "q", "q_H")  # without species / the binary's


@dataclass(frozen=True)
class SpeciesIntegrals:
    """The solved species' column integrals per station: q_species (their mass fluxes; None where
    not measured, as in a derivative), f_means = int_0^1 f_i dxi, xif_means = int_0^1 xi f_i dxi;
    ``names`` and ``ratios``: every species', the reference first."""

    q_species: list | None
    f_means: list
    xif_means: list
    names: tuple
    ratios: tuple


@dataclass(frozen=True)
class Profiles:
    """Per-station column quantities (profiles.csv), each measured with the quadrature of
    the solver's own discretisation, so that the flux it imposes is the flux measured:
    h, v_avg = int_0^1 u dxi, the mass flux q = int_0^h phi rho u dy and, in scenes with
    species (``names``, the reference first, with density ``ratios``), every species' centre of
    mass (``ycom``, the reference first) and the solved species' mass fluxes
    ``q_species`` = int_0^h phi r_i f_i u dy. dycom = y_com of the lightest species minus that
    of the heaviest; a binary also has the columns ycom_H, ycom_L and q_H of the heavier species
    (its solved one) and the lighter."""

    x: np.ndarray
    h: np.ndarray
    v_avg: np.ndarray
    q: np.ndarray | None = None  # None only in a folder written before q was stored
    names: tuple[str, ...] | None = None
    ratios: tuple[float, ...] | None = None
    ycom: tuple[np.ndarray, ...] | None = None
    q_species: tuple[np.ndarray, ...] | None = None

    @classmethod
    def from_integrals(cls, x, h, U, q, species: SpeciesIntegrals | None = None) -> Profiles:
        """From the column integrals U, q and, with species, their column integrals ``species``."""
        if species is None:
            return cls(x=x, h=h, v_avg=U, q=q)
        ycom = centres_of_mass(h, species.f_means, species.xif_means)
        return cls(x=x, h=h, v_avg=U, q=q, names=tuple(species.names), ratios=tuple(species.ratios),
                   ycom=(ycom[-1], *ycom[:-1]),
                   q_species=None if species.q_species is None else tuple(species.q_species))

    @property
    def heaviest(self) -> int | None:
        r = self.ratios
        return None if r is None else max(range(len(r)), key=lambda i: (r[i], i))

    @property
    def binary(self) -> bool:
        return self.names is not None and len(self.names) == 2

    @property
    def dycom(self):
        return None if self.ycom is None else self.ycom[0] - self.ycom[self.heaviest]

    @property
    def ycom_H(self):
        return self.ycom[1] if self.binary else None

    @property
    def ycom_L(self):
        return self.ycom[0] if self.binary else None

    @property
    def q_H(self):
        return self.q_species[0] if self.binary and self.q_species is not None else None

    def columns(self) -> dict[str, np.ndarray | None]:
        """The columns of profiles.csv, in order (None: a column the scene does not have): x, h, v_avg,
        (the binary's ycom_H, ycom_L,) dycom, q, (q_H,) then ycom_<name> of every species and q_<name>
        of the solved ones (a name already a column, as the binary shortcut's L and H, once)."""
        out = {k: self.column(k) for k in PROFILE_COLUMNS if self.names is None or self.binary
               or k not in ("ycom_H", "ycom_L", "q_H")}
        for i, name in enumerate(self.names or ()):
            out.setdefault(f"ycom_{name}", self.ycom[i])
        for name, qk in zip((self.names or ())[1:], self.q_species or ()):
            out.setdefault(f"q_{name}", qk)
        return out

    def column(self, key: str) -> np.ndarray | None:
        """A column of profiles.csv by name (ycom_<name>, q_<name> included; None if absent)."""
        if key in PROFILE_COLUMNS and (getattr(self, key) is not None or key in ("ycom_H", "ycom_L", "q_H")
                                       and self.binary):
            return getattr(self, key)
        for prefix, values, first in (("ycom_", self.ycom, 0), ("q_", self.q_species, 1)):
            name = key.removeprefix(prefix)
            if key.startswith(prefix) and values is not None and name in (self.names or ())[first:]:
                return values[self.names.index(name) - first]
        return None

    @classmethod
    def from_columns(cls, cols: dict, names=None, ratios=None) -> Profiles:
        """From the columns of a profiles.csv (``names``, ``ratios``: its species', from its summary)."""
        if names is None:
            return cls(x=cols["x"], h=cols["h"], v_avg=cols["v_avg"], q=cols.get("q"))
        ycom = tuple(cols[f"ycom_{n}"] for n in names)
        q_species = tuple(cols.get(f"q_{n}") for n in names[1:])
        return cls(x=cols["x"], h=cols["h"], v_avg=cols["v_avg"], q=cols.get("q"), names=tuple(names),
                   ratios=tuple(ratios), ycom=ycom, q_species=None if any(q is None for q in q_species) else q_species)

    def at(self, key: str, x) -> np.ndarray | None:
        """Column ``key`` interpolated linearly at the stations ``x`` (None if absent)."""
        values = self.column(key)
        return None if values is None else np.interp(x, self.x, values)


def fraction_fields(names, solved) -> dict[str, np.ndarray]:
    """The fraction fields of a Solution from the ``solved`` species' arrays: f_<name> of every species
    (the reference's the remainder) and, for a binary, f = the heavy fraction."""
    solved = tuple(np.asarray(fk, float) for fk in solved)
    out = {"f": solved[0]} if len(solved) == 1 else {}
    return out | {f"f_{n}": v for n, v in zip(names, (remainder(solved), *solved))}


@dataclass(frozen=True)
class Solution:
    """One solve on the solver's own grid: stations x (the columns), points xi across the
    layer (FEM nodes, or marching cell centres), h(x), the nodal ``fields`` (u, and f in
    binary scenes, each of shape (len(x), len(xi))), the per-station ``profiles`` and the
    method's solve statistics (``stats``: mesh, unknowns, Newton iterations, ... for
    summary.json). With species the fields are f_<name> for every species (the reference
    first) and, in a binary, f: the heavy fraction. ``write_fields`` writes the method's field file
    (fields.vtu) into a folder and
    names them (collective under MPI; the FEM's need its dolfinx mesh).

    ``case`` and ``model`` are the validated case and its model (model/chute.py) the solve
    was of. ``profiles`` is None for the last state of a failed solve (no valid column
    integrals). A folder read back has ``case`` and ``model`` None (its case is
    ``summary["case"]`` as stored: a result stays readable when the schema or a table file
    moves on) and ``summary`` set.

    ``state`` is the method's converged discrete state in its own terms (the FEM: the
    snapshot of its unknowns, fem/states.warm_state), a start for the solve of a
    neighbouring case (runs/batch.py); None where the method takes no start (and in a folder
    read back: it is not written).

    ``summary`` is what summary.json holds (every derived result, runs/summary.py): set on a
    solution returned by ``chutefem.solve`` and on one read back from a run folder. ``writer``
    writes the solution as a run folder (``write``); the layer that finishes a solve sets it
    (runs/dispatch.py), as the solver sets ``write_fields``."""

    method: str
    scene: str
    x: np.ndarray
    xi: np.ndarray
    h: np.ndarray
    fields: dict[str, np.ndarray]
    profiles: Profiles | None
    stats: dict = field(default_factory=dict)
    case: Case | None = None
    model: ChuteModel | None = None
    summary: dict | None = None
    write_fields: Callable[[Path], list[str]] | None = None
    state: dict | None = None
    writer: Callable[..., Path] | None = None

    def write(self, folder: Path | str, force: bool = False, comm=None) -> Path:
        """Write this solution as a run folder (summary.json, profiles.csv, fields); refuses an existing
        folder unless ``force``. Collective under MPI (``comm``: the solve's)."""
        if self.writer is None:
            raise ValueError("this solution cannot be written: it was read from a run folder or is the last "
                             "state of a failed solve (write a solution that chutefem.solve returned)")
        return self.writer(self, Path(folder), force, comm)

    @property
    def f_range(self) -> tuple[float, float] | None:
        """(min, max) over the solved species' fraction fields (the binary's heavy f), None without species."""
        fs = [self.fields[k] for k in self.solved_fields()]
        return None if not fs else (float(min(f.min() for f in fs)), float(max(f.max() for f in fs)))

    def species_fields(self) -> dict[str, np.ndarray]:
        """Every species' fraction field by species name (the reference first), {} without species."""
        names = (self.profiles.names if self.profiles is not None else None) or self.summary_names()
        return {n: self.fields[f"f_{n}"] for n in names or () if f"f_{n}" in self.fields}

    def solved_fields(self) -> list[str]:
        """The names of the solved species' fraction fields: f_<name> of every species but the reference."""
        names = (self.profiles.names if self.profiles is not None else None) or self.summary_names()
        return [f"f_{n}" for n in (names or ())[1:] if f"f_{n}" in self.fields]

    def summary_names(self) -> tuple[str, ...] | None:
        species = (self.summary or {}).get("species")
        return tuple(species) if isinstance(species, dict) else None

    def profile(self, key: str, x=None) -> np.ndarray | None:
        """Profile ``key`` at the stations ``x`` (default: its own)."""
        return self.profiles.at(key, self.profiles.x if x is None else x)

    def field_at(self, name: str, x: float, xi: np.ndarray) -> np.ndarray | None:
        """Field ``name`` at station x, linear in x between columns and in xi (None if absent)."""
        if name not in self.fields:
            return None
        X, A = self.x, self.fields[name]
        j = int(np.clip(np.searchsorted(X, x) - 1, 0, len(X) - 2))
        t = (x - X[j]) / (X[j + 1] - X[j])
        return np.interp(xi, self.xi, (1 - t) * A[j] + t * A[j + 1])

    def xi_range(self) -> tuple[float, float]:
        return float(self.xi[0]), float(self.xi[-1])

    def scalar(self, key: str) -> float | None:
        """A number of summary.json (None when absent or null)."""
        v = (self.summary or {}).get(key)
        return None if v is None else float(v)
