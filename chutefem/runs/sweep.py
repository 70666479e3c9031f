"""Parameter sweeps: a base case times a grid of overrides, resumable, in parallel.

A sweep file is YAML::

    name: theta29_rho_fT            # output folder runs/sweeps/<name>/ (default: the file's stem)
    base: ../default.yaml           # a case file (relative to this file) or an inline case
    method: fem                     # fem | marching | baseline
    grid:                           # key path -> list of values; points = product
      material.density_ratio: [1.1, 1.5, 1.9, 2.3, 2.7]
      inlet.concentration.value: [0.1, 0.3, 0.5, 0.7]
    set: {numerics.nxi: 100}        # optional: key path -> value for every point (not in the point names)

Each point is an ordinary run in ``<out>/<point>/`` (runs/folder.py), run by the
batch engine (runs/batch.py): a killed sweep restarted with the same command skips
the points whose folder holds this very case (the base file may have changed: a point
computed for another case is recomputed, and the log names the change), and never
mistakes a half-written one for finished. Points run in parallel: a process pool on
one machine (``--jobs``), or ``mpi4py.futures`` over MPI ranks under ``mpiexec -n N``
(rank 0 hands out points; every point solves serially on its rank).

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

from ..errors import InputError
from ..loading import apply_overrides, case_from_dict, format_validation_error, read_case_dict
from .batch import Job, run_here, run_jobs
from .dispatch import METHODS, RENAMED
from .folder import SUMMARY, write_json, write_text

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$"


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
    return f"{v:g}" if isinstance(v, float) else str(v)


def point_name(assignment: dict[str, Any]) -> str:
    return "__".join(f"{k.split('.')[-1]}-{_fmt(v)}" for k, v in assignment.items())


def load_sweep(path: Path):
    """Return (spec, base case dict, base dir, list of (point name, assignment, case))."""
    path = Path(path)
    raw = read_case_dict(path)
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
    return spec, base, base_dir, points


def grid_point(spec: SweepSpec, assignment: dict[str, Any]) -> tuple[float, ...]:
    """Where a point lies in the grid, in grid steps (the index of its value along each key)."""
    return tuple(float(spec.grid[k].index(v)) for k, v in assignment.items())


def _scalar_items(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if isinstance(v, (int, float, str, bool)) or v is None}


def run_sweep(path: Path, out_root: Path | None = None, jobs: int = 1, progress=None,
              log: Callable = lambda *a, **k: None, cold: bool = False) -> Path:
    spec, _, _, points = load_sweep(path)
    out = Path(out_root) if out_root is not None else Path("runs") / "sweeps" / spec.name
    out.mkdir(parents=True, exist_ok=True)
    batch = [Job(name, case, spec.method, out / name, grid_point(spec, assignment))
             for name, assignment, case in points]
    records = run_jobs(batch, run_here, parallel=jobs, progress=progress, log=log, neighbours=not cold)
    if records is None:  # an MPI worker rank
        return out
    _write_table(out, spec, points, records)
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
