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
from .model.closures import centres_of_mass
from .schema import Case

PROFILE_COLUMNS = ("x", "h", "v_avg", "ycom_H", "ycom_L", "dycom", "q", "q_H")


@dataclass(frozen=True)
class Profiles:
    """Per-station column quantities (profiles.csv), each measured with the quadrature of
    the solver's own discretisation, so that the flux it imposes is the flux measured:
    h, v_avg = int_0^1 u dxi, the mass flux q = int_0^h phi rho u dy and, in binary
    scenes, the heavy flux q_H = int_0^h phi r f u dy and the centres of mass y_com."""

    x: np.ndarray
    h: np.ndarray
    v_avg: np.ndarray
    q: np.ndarray | None = None  # None only in a folder written before q was stored
    q_H: np.ndarray | None = None
    ycom_H: np.ndarray | None = None
    ycom_L: np.ndarray | None = None

    @classmethod
    def from_integrals(cls, x, h, U, q, q_H=None, f_mean=None, xif_mean=None) -> Profiles:
        """From the column integrals U, q, q_H, f_mean = int_0^1 f dxi, xif_mean = int_0^1 xi f dxi."""
        if f_mean is None:
            return cls(x=x, h=h, v_avg=U, q=q)
        ycom_H, ycom_L = centres_of_mass(h, f_mean, xif_mean)
        return cls(x=x, h=h, v_avg=U, q=q, q_H=q_H, ycom_H=ycom_H, ycom_L=ycom_L)

    @property
    def dycom(self):
        return None if self.ycom_H is None else self.ycom_L - self.ycom_H

    def columns(self) -> dict[str, np.ndarray | None]:
        """The columns of profiles.csv, in order (None: a column the scene does not have)."""
        return {k: getattr(self, k) for k in PROFILE_COLUMNS}

    def at(self, key: str, x) -> np.ndarray | None:
        """Column ``key`` interpolated linearly at the stations ``x`` (None if absent)."""
        values = getattr(self, key)
        return None if values is None else np.interp(x, self.x, values)


@dataclass(frozen=True)
class Solution:
    """One solve on the solver's own grid: stations x (the columns), points xi across the
    layer (FEM nodes, or marching cell centres), h(x), the nodal ``fields`` (u, and f in
    binary scenes, each of shape (len(x), len(xi))), the per-station ``profiles`` and the
    method's solve statistics (``stats``: mesh, unknowns, Newton iterations, ... for
    summary.json). ``write_fields`` writes the method's field file (fields.vtu) into a folder and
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
        f = self.fields.get("f")
        return None if f is None else (float(f.min()), float(f.max()))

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
