"""The FEM's built-in cross-check: the marching solution on the same cells across the layer.

Every coupled FEM run (``numerics.cross_check``, on by default) is compared with the
marching solver's solution of the same case at the FEM's nxi and surface grading, marched
with the FEM start's loose step control (runs/dispatch.START_RTOL: its step error is far
below the difference across the layer), with compare's table (difference.py: h and v_avg max
relative, y_com and Delta y_com max absolute, the fields, at the stations 0.1 L .. L),
reported in summary.json under ``marching_difference``. The march the FEM's strategy made
for its start is reused when it has that nxi (a single-level run, or a failed level's last
resort); otherwise it costs one more such march (~0.3-0.6 s at nxi = 50).

The two discretisations share the model and nothing else (finite volumes in xi
cell-centred against vertex-centred, adaptive BDF2 in x against the FEM's fixed
cells), so their difference measures how far the run is from resolving the case.
Where it exceeds what docs/stiff-cases.md documents for the run's resolution class
(CLASSES: the largest difference measured over the stiff-case matrix on such meshes,
with a margin), the run says so: a converged-looking result that the other
discretisation contradicts does not go by unmentioned.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..solution import Solution
from .difference import differences

CHECKED = ("h", "v_avg", "dycom")  # the quantities held against a class's bounds


@dataclass(frozen=True)
class ResolutionClass:
    """Meshes with at least ``min_nxi`` cells across the layer graded at least ``min_grading``
    to the surface, and the FEM-marching differences documented for them: ``relative`` for h
    and v_avg, ``dycom`` (absolute, in d) for Delta y_com."""

    name: str
    min_nxi: int
    min_grading: float
    relative: float
    dycom: float

    def admits(self, numerics) -> bool:
        return numerics.nxi >= self.min_nxi and numerics.surface_grading >= self.min_grading

    def bound(self, key: str) -> float:
        return self.dycom if key == "dycom" else self.relative


# finest first: a mesh belongs to the first class that admits it. The bounds are the largest
# differences measured on the stiff cases on such meshes (docs/stiff-cases.md, "The built-in
# cross-check") with a margin: paper class (every row of the stiff matrix) h 3.0e-3, v_avg 1.1e-3
# (r = 10, 37.45 deg), Delta y_com 0.46 d (Bagnold inlet h0 = 100: a 57 d layer on 50 cells);
# CI class h 1.9e-2, v_avg 6.4e-3, Delta y_com 0.77 d (r = 10 graded 10/10)
CLASSES = (
    ResolutionClass("paper (nxi >= 50, surface_grading >= 10)", 50, 10.0, relative=1e-2, dycom=0.6),
    ResolutionClass("CI (nxi >= 20)", 20, 1.0, relative=3e-2, dycom=1.2),
)


def resolution_class(numerics) -> ResolutionClass | None:
    """The documented class of a run's mesh across the layer (None: coarser than any)."""
    return next((c for c in CLASSES if c.admits(numerics)), None)


def marching_difference(fem: Solution, march: Solution | None, reused: bool, error: str | None = None
                        ) -> tuple[dict, list[str]]:
    """(summary.json's ``marching_difference`` record, the warnings it raises) of the FEM solution
    ``fem`` against ``march``, the marching solution at the FEM's nxi (None: the marching solver
    failed on the case, with ``error``)."""
    n = fem.case.numerics
    record = {"marching_nxi": n.nxi, "marching_surface_grading": n.surface_grading,
              "reused_marching_start": reused}
    if march is None:
        record["marching"] = f"failed: {error}"
        return record, [f"the built-in cross-check could not run: the marching solver failed on this case at "
                        f"nxi = {n.nxi} ({error})"]
    table, _ = differences(fem, march, fem.case.chute.length)
    record["marching_steps"] = march.stats["mesh"]["steps"]
    record["marching_step_control"] = march.stats["mesh"]["step_control"]
    record["marching_wall_time_s"] = march.stats["wall_time_s"]
    record["differences"] = table
    cls = resolution_class(n)
    if cls is None:
        record["resolution_class"] = None
        return record, []
    record["resolution_class"] = cls.name
    record["bounds"] = {k: cls.bound(k) for k in CHECKED}
    over = [k for k in CHECKED if k in table and table[k] > cls.bound(k)]
    record["within_bounds"] = not over
    if not over:
        return record, []
    parts = ", ".join(f"{k} {table[k]:.2g} (documented {cls.bound(k):g})" for k in over)
    return record, [f"the FEM and the marching solver, on the same {n.nxi} cells across the layer, differ by more "
                    f"than documented for the resolution class {cls.name}: {parts} at the stations 0.1 L .. L "
                    "(marching_difference in summary.json). The case is not resolved on this mesh: refine "
                    "numerics.nxi (and numerics.nx), or compare with a finer --method marching run."]
