"""Parameter sweeps: a base case times a grid of overrides, resumable, in parallel.

A sweep file is YAML::

    name: theta29_rho_fT            # output folder runs/sweeps/<name>/ (default: the file's stem)
    base: ../default.yaml           # a case file (relative to this file) or an inline case
    method: fem                     # fem | marching | paper
    grid:                           # key path -> list of values; points = product
      material.density_ratio: [1.1, 1.5, 1.9, 2.3, 2.7]
      inlet.concentration.value: [0.1, 0.3, 0.5, 0.7]

Each point is an ordinary run in ``<out>/<point>/`` written atomically (see
output.py), so a killed sweep restarted with the same command skips finished
points and never mistakes a half-written one for finished. Points run in
parallel on an existing engine: a process pool on one machine
(``--jobs``), or ``mpi4py.futures`` over MPI ranks under ``mpiexec -n N``
(rank 0 hands out points; every point solves serially on its rank).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import re
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .config import apply_overrides, case_from_dict, format_validation_error, read_case_dict
from .errors import ChutefemError, InputError
from .output import SUMMARY, write_json


NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$"


class SweepSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(pattern=NAME_PATTERN, description="sweep name (output folder; default: the file's stem)")
    base: str | dict = Field(description="a case file path (relative to the sweep file) or an inline case")
    method: Literal["fem", "marching", "paper"] = "fem"
    grid: dict[str, list[Any]] = Field(description="key path -> list of values")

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
    """Return (spec, base case dict, base dir, list of (point name, overrides))."""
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
    keys = list(spec.grid)
    points = []
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        assignment = dict(zip(keys, values))
        overrides = [f"{k}={json.dumps(v)}" for k, v in assignment.items()]
        points.append((point_name(assignment), assignment, overrides))
    # validate every point up front: a typo in the grid fails before any solve
    for name, _, overrides in points:
        data = apply_overrides(base, overrides)
        data["name"] = name
        case_from_dict(data, f"{path} (point {name})", base_dir)
    return spec, base, base_dir, points


def _run_point(base: dict, base_dir: str, name: str, overrides: list[str], method: str, target: str) -> dict:
    """Worker: one point, serial. Returns its summary or its error."""
    from .workflows import run_case

    data = apply_overrides(base, overrides)
    data["name"] = name
    try:
        case = case_from_dict(data, name, Path(base_dir))
        from mpi4py import MPI

        run_case(case, method, Path(target), force=False, log=lambda *a, **k: None, comm=MPI.COMM_SELF)
        return {"status": "ok", **json.loads((Path(target) / SUMMARY).read_text())}
    except ChutefemError as exc:
        return {"status": "failed", "error": str(exc)}
    except Exception as exc:  # noqa: BLE001 - one broken point must not end the sweep
        return {"status": "failed", "error": f"internal error ({type(exc).__name__}: {exc})"}


def _scalar_items(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if isinstance(v, (int, float, str, bool)) or v is None}


def run_sweep(path: Path, out_root: Path | None = None, jobs: int = 1, progress=None) -> Path:
    spec, base, base_dir, points = load_sweep(path)
    out = Path(out_root) if out_root is not None else Path("runs") / "sweeps" / spec.name
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    todo = []
    for name, assignment, overrides in points:
        target = out / name
        if (target / SUMMARY).is_file():
            results[name] = {"status": "ok", **json.loads((target / SUMMARY).read_text())}
        else:
            todo.append((name, assignment, overrides, target))
    executor = _executor(jobs)
    with executor as pool, (progress or null_progress)(len(points), len(points) - len(todo)) as advance:
        if pool is None:  # an MPI worker rank: it served points and has nothing else to do
            return out
        futures: dict[Future, str] = {
            pool.submit(_run_point, base, str(base_dir), name, overrides, spec.method, str(target)): name
            for name, _, overrides, target in todo
        }
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            advance(futures[fut], results[futures[fut]]["status"])
    _write_table(out, spec, points, results)
    return out


def _write_table(out: Path, spec: SweepSpec, points, results) -> None:
    rows = []
    for name, assignment, _ in points:
        res = results.get(name, {"status": "missing"})
        rows.append({"point": name, **assignment, **_scalar_items(res)})
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys and k != "case"]
    tmp = out / ".results.csv.partial"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    tmp.replace(out / "results.csv")
    write_json(out / "sweep.json", {"name": spec.name, "method": spec.method, "grid": spec.grid,
                                    "points": len(points),
                                    "failed": [r["point"] for r in rows if r.get("status") != "ok"]})


class _Serial:
    """A stand-in executor that runs points in this process (jobs = 1)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *args):
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - re-raised by result()
            fut.set_exception(exc)
        return fut


def _executor(jobs: int):
    import dolfinx_solver  # noqa: F401  (sets up the PETSc/MPI libraries before mpi4py)
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        from mpi4py.futures import MPICommExecutor

        # PetscInitialize (and dolfinx's start-up) are collective over COMM_WORLD:
        # do them on every rank now, or the first worker to solve waits forever
        import dolfinx  # noqa: F401
        from petsc4py import PETSc  # noqa: F401

        return MPICommExecutor(MPI.COMM_WORLD, root=0)
    if jobs > 1:
        import multiprocessing as mp

        return ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"))
    return _Serial()


class null_progress:
    """A progress display that shows nothing (the default for library use)."""

    def __init__(self, total, done):
        pass

    def __enter__(self):
        return lambda name, status: None

    def __exit__(self, *exc):
        return False
