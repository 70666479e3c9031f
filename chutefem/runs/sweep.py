"""Parameter sweeps: a base case times a grid of overrides, resumable, in parallel.

A sweep file is YAML::

    name: theta29_rho_fT            # output folder runs/sweeps/<name>/ (default: the file's stem)
    base: ../default.yaml           # a case file (relative to this file) or an inline case
    method: fem                     # fem | marching | baseline
    grid:                           # key path -> list of values; points = product
      material.density_ratio: [1.1, 1.5, 1.9, 2.3, 2.7]
      inlet.concentration.value: [0.1, 0.3, 0.5, 0.7]
      # (a value may be a block, e.g. a mixture's inlet.concentration.values: {glass: 0.4, ...})
    set: {numerics.nxi: 100}        # optional: key path -> value for every point (not in the point names)

Every point is validated before the first solve (``load_sweep``: the schema, the scene
rules, the flowing window and the method's options), so that ``chutefem validate`` and
the sweep itself refuse a grid with a point that cannot be solved, naming it.

Each point is an ordinary run in ``<out>/<point>/`` (runs/folder.py), run by the
batch engine (runs/batch.py). Into an existing folder a sweep needs ``--reuse`` (a
killed sweep restarted with it skips the points whose folder holds this very case and
never mistakes a half-written one for finished) or ``--force``; a point whose folder
holds a result for another case (the base file changed) is replaced only with
``--force``, and the log names the change. Points run in parallel: a process pool on
one machine (``--jobs``), or ``mpi4py.futures`` over MPI ranks under ``mpiexec -n N``
(rank 0 hands out points; every point solves serially on its rank). A sweep in which a
point failed writes its table (the failed points with their reason) and raises a
SolverError naming them (exit 1).

Neighbours: the points run in an order that walks the grid, each started from the
converged state of its nearest point solved before it (in grid steps: one value along
one key is one step), the FEM falling back to its cold strategy when Newton fails from
it (runs/batch.py). ``cold=True`` (``chutefem sweep --cold``) solves every point from
the beginning, in the file's order.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ..errors import ChutefemError, InputError, SolverError, clip
from ..loading import apply_overrides, case_from_dict, format_validation_error, read_case_dict
from .batch import FRESH, Existing, Job, check_reuse, run_here, run_jobs
from .dispatch import METHODS, RENAMED, check_method
from .folder import SUMMARY, write_json, write_text

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$"
CASE_ONLY_KEYS = {"scene", "chute", "material", "inlet", "flow", "model", "numerics"}  # a case's, never a sweep's


class SweepSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(pattern=NAME_PATTERN, description="sweep name (output folder; default: the file's stem)")
    base: str | dict = Field(description="a case file path (relative to the sweep file) or an inline case")
    method: Literal[METHODS] = "fem"
    grid: dict[str, list[Any]] = Field(description="key path -> list of values")
    set: dict[str, Any] = Field({}, description="key path -> value applied to every point before its grid values "
                                "(not part of the point names)")

    @field_validator("method", mode="before")
    @classmethod
    def _renamed(cls, m):
        if m in RENAMED:
            raise ValueError(f"method '{m}' is now called '{RENAMED[m]}': write method: {RENAMED[m]}")
        return m

    @field_validator("grid")
    @classmethod
    def _non_empty(cls, g):
        if not g:
            raise ValueError("grid needs at least one key path with a list of values")
        for k, v in g.items():
            if not v:
                raise ValueError(f"grid key '{k}' has an empty list of values")
        return g


def _fmt(v) -> str:
    """A grid value in a point's name: numbers in %g, a block (a mixture's inlet fractions) as
    name+value pairs joined by _ (glass0.4_alumina0.3_steel0.3)."""
    if isinstance(v, dict):
        return "_".join(f"{k}{_fmt(x)}" for k, x in v.items())
    return f"{v:g}" if isinstance(v, float) else str(v)


def point_name(assignment: dict[str, Any]) -> str:
    return "__".join(f"{k.split('.')[-1]}-{_fmt(v)}" for k, v in assignment.items())


def load_sweep(path: Path):
    """Return (spec, base case dict, base dir, list of (point name, assignment, case))."""
    path = Path(path)
    raw = read_case_dict(path, "sweep file")
    if isinstance(raw, dict) and "grid" not in raw and set(raw) & CASE_ONLY_KEYS:
        raise InputError(
            f"{path} is a case file, not a sweep (a sweep has base: and grid:, docs/usage.md): solve it with "
            f"'chutefem run {path}', or make a sweep file whose base: is it."
        )
    if isinstance(raw, dict) and "name" not in raw:
        if not re.fullmatch(NAME_PATTERN, path.stem):
            raise InputError(
                f"invalid sweep {path}: it has no 'name:' and its file name '{path.stem}' cannot stand in for one "
                "(a name is letters, digits, _ . + -, the output folder's name): add 'name: <name>' or rename the file"
            )
        raw = {"name": path.stem, **raw}
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as err:
        msg = format_validation_error(err, str(path)).replace("invalid case", "invalid sweep")
        raise InputError(msg) from None
    if isinstance(spec.base, str):
        base_path = (path.parent / spec.base).resolve()
        base, base_dir = read_case_dict(base_path), base_path.parent
    else:
        base, base_dir = dict(spec.base), path.parent.resolve()
    if spec.set:
        base = apply_overrides(base, [f"{k}={json.dumps(v)}" for k, v in spec.set.items()])
    keys = list(spec.grid)
    points = []
    # every point is validated up front: a typo in the grid fails before any solve
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        assignment = dict(zip(keys, values))
        name = point_name(assignment)
        data = apply_overrides(base, [f"{k}={json.dumps(v)}" for k, v in assignment.items()])
        data["name"] = name
        points.append((name, assignment, case_from_dict(data, f"{path} (point {name})", base_dir)))
    check_solvable(path, spec, points)
    return spec, base, base_dir, points


def check_solvable(path: Path, spec: SweepSpec, points) -> None:
    """An InputError naming every point that no solve could succeed on (outside the flowing
    window, an option the sweep's method does not implement): found here, before the first solve."""
    bad = []
    for name, _, case in points:
        try:
            check_method(spec.method, case, option="method:")
            case.check_flowing_window()
        except ChutefemError as exc:
            bad.append(f"{name}: {clip(str(exc), 400).rstrip('.')}")
    if bad:
        shown = "; ".join(bad[:3]) + (f"; and {len(bad) - 3} more" if len(bad) > 3 else "")
        raise InputError(f"invalid sweep {path}: {len(bad)} of {len(points)} points cannot be solved: {shown}. "
                         "Remove those values from the grid (or change the base case) and retry.")


def grid_point(spec: SweepSpec, assignment: dict[str, Any]) -> tuple[float, ...]:
    """Where a point lies in the grid, in grid steps (the index of its value along each key)."""
    return tuple(float(spec.grid[k].index(v)) for k, v in assignment.items())


def _scalar_items(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if isinstance(v, (int, float, str, bool)) or v is None}


def run_sweep(path: Path, out_root: Path | None = None, jobs: int = 1, progress=None,
              log: Callable = lambda *a, **k: None, cold: bool = False, existing: Existing = FRESH) -> Path:
    """Solve every point of the sweep file ``path`` into ``out_root`` (default runs/sweeps/<name>/)
    and tabulate them (results.csv, sweep.json); ``existing``: runs/batch.check_reuse.
    Returns the folder; a SolverError naming the failed points (after the table is written)."""
    spec, _, _, points = load_sweep(path)
    out = Path(out_root) if out_root is not None else Path("runs") / "sweeps" / spec.name
    batch = [Job(name, case, spec.method, out / name, grid_point(spec, assignment))
             for name, assignment, case in points]
    check_reuse(batch, out, existing, "sweep", "point")
    out.mkdir(parents=True, exist_ok=True)
    records = run_jobs(batch, run_here, parallel=jobs, force=existing.force and not existing.reuse,
                       progress=progress, log=log,
                       neighbours=not cold)
    if records is None:  # an MPI worker rank
        return out
    _write_table(out, spec, points, records)
    failed = [(name, records[name].get("error", "")) for name, _, _ in points if records[name]["status"] != "ok"]
    if failed:
        listed = "; ".join(f"{name}: {clip(why, 300).rstrip('.')}" for name, why in failed[:5])
        more = f"; and {len(failed) - 5} more" if len(failed) > 5 else ""
        raise SolverError(f"{len(failed)} of {len(points)} sweep points failed: {listed}{more}. {out}/results.csv "
                          "has every point (status, error); rerun with --reuse to retry only the failed ones.")
    return out


def _write_table(out: Path, spec: SweepSpec, points, records: dict[str, dict]) -> None:
    rows = []
    for name, assignment, _ in points:
        rec = records.get(name, {"status": "missing"})
        res = {"status": "failed", "error": rec["error"]} if rec["status"] != "ok" else \
            {"status": "ok", **json.loads((out / name / SUMMARY).read_text())}
        rows.append({"point": name, **assignment, **_scalar_items(res)})
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys and k != "case"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    write_text(out / "results.csv", buf.getvalue())
    write_json(out / "sweep.json", {"name": spec.name, "method": spec.method, "grid": spec.grid,
                                    "points": len(points),
                                    "failed": [r["point"] for r in rows if r.get("status") != "ok"]})
