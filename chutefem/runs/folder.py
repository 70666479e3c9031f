"""Run folders: one writer and one reader of a :class:`~chutefem.solution.Solution`.

A run folder holds summary.json (the case, the method, its solve statistics, every
derived result of runs/summary.py and the units of the field file's fields),
profiles.csv (one row per station), fields.npz (the nodal fields on the solver's grid)
and fields.vtu (the field file, fieldfile.py: the same format for every method). This module
decides what goes in it (``write_run``) and reads it back (``read_run``); nothing else
writes or parses a run folder.

Folders are complete or absent, never half-written: a run writes into a hidden
temporary folder beside its target and renames it into place only when everything
is written, so an interrupted or failed run leaves no folder that looks finished.
An existing result is never silently overwritten (``force=True`` replaces it). A
failed solve may keep its last state for inspection under ``<target>.FAILED``, a name
no reader takes for a result. Single files beside run folders (tables, figures) go
through ``atomic_file``, the same rename-into-place for one file.

summary.json carries ``provenance`` (chutefem/provenance.py: versions, commit, command line,
start time) and ``resume_key``, a hash of the validated case (table files by
content) and the method: the identity of the result, by which runs/batch.py tells a
finished point from one computed for another case.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import math
import os
import shutil
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fieldfile import field_units
from ..provenance import provenance
from ..schema import Case
from ..solution import Profiles, Solution
from .summary import summary_of

SUMMARY = "summary.json"
PROFILES = "profiles.csv"
FIELDS = "fields.npz"


def default_run_dir(case_name: str, method: str, root: Path | str = "runs", variant: str | None = None) -> Path:
    """runs/<name>/<method>/, or runs/<name>/<method>__<variant>/ for a case with overrides."""
    return Path(root) / case_name / (f"{method}__{variant}" if variant else method)


VARIANT_TEXT = 48  # characters of the readable part of a variant name


def _value_at(data: dict, key: str):
    for part in key.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def _label(value) -> str:
    """A value as folder-name text: numbers as %g, a file path by its stem, no other characters
    than letters, digits and _ . + -."""
    if isinstance(value, bool) or value is None:
        text = json.dumps(value)
    elif isinstance(value, float):
        text = f"{value:g}"
    elif isinstance(value, str) and ("/" in value or value.endswith((".csv", ".msh"))):
        text = Path(value).stem
    elif isinstance(value, (dict, list)):
        text = "block"
    else:
        text = str(value)
    return "".join(c for c in text if c.isalnum() or c in "_.+-")[:16] or "x"


def variant_name(case: Case, keys: list[str]) -> str | None:
    """The folder suffix of ``case`` run with ``--set`` overrides of ``keys``: the overridden keys'
    last parts and validated values (``theta_deg-29__nx-500``, cut to VARIANT_TEXT characters) and
    a hash of those validated values, so that the name is stable across reruns, tells apart the
    overrides its readable part cannot, and a rerun finds its folder. None without overrides
    (``name`` itself names the case folder and is left out)."""
    keys = sorted(k for k in keys if k != "name")
    if not keys:
        return None
    dump = case.model_dump(mode="json")
    values = {k: _value_at(dump, k) for k in keys}
    text = "__".join(f"{k.split('.')[-1]}-{_label(v)}" for k, v in values.items())[:VARIANT_TEXT].rstrip("_-")
    digest = hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:6]
    return f"{text}_{digest}"


def _check_target(target: Path, force: bool) -> None:
    for parent in [target, *target.parents]:
        if parent.exists() and not parent.is_dir():
            raise InputError(
                f"output path {target}: {parent} exists and is a file, not a folder. "
                "Choose another --out or remove the file."
            )
    if target.exists() and not force:
        raise InputError(
            f"output folder {target} already exists. Pass --force to replace it, or choose another --out."
        )
    # probe now, before any solve: the parent must be creatable and writable
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        probe = target.parent / f".{target.name}.probe-{os.getpid()}"
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise InputError(
            f"cannot write the output folder {target}: {exc.strerror or exc}. "
            "Check permissions or choose another --out."
        ) from None


@contextlib.contextmanager
def atomic_run_dir(target: Path, force: bool = False):
    """Yield a temporary folder; move it to ``target`` when the block succeeds."""
    target = Path(target)
    _check_target(target, force)
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = parent / f".{target.name}.partial-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
    except OSError as exc:
        raise InputError(
            f"cannot create the output folder under {parent}: {exc.strerror or exc}. "
            "Check permissions or choose another --out."
        ) from None
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if target.exists():
        trash = parent / f".{target.name}.old-{os.getpid()}"
        target.rename(trash)
        shutil.rmtree(trash, ignore_errors=True)
    shutil.rmtree(parent / f"{target.name}.FAILED", ignore_errors=True)
    tmp.rename(target)


def check_target(target: Path, force: bool, comm=None) -> None:
    """Fail early (before a solve) if ``target`` cannot be written; collective."""
    if comm is None or comm.size == 1:
        return _check_target(Path(target), force)
    err = None
    if comm.rank == 0:
        try:
            _check_target(Path(target), force)
        except InputError as exc:
            err = str(exc)
    err = comm.bcast(err, root=0)
    if err is not None:
        raise InputError(err)


@contextlib.contextmanager
def collective_run_dir(target: Path, force: bool, comm=None):
    """:func:`atomic_run_dir` for MPI: rank 0 owns the folder, every rank writes into it."""
    if comm is None or comm.size == 1:
        with atomic_run_dir(target, force) as tmp:
            yield tmp
        return
    tmp = None
    if comm.rank == 0:
        cm = atomic_run_dir(target, force)
        tmp = cm.__enter__()
    tmp = comm.bcast(tmp, root=0)
    try:
        yield tmp
        comm.barrier()
    except BaseException as exc:
        if comm.rank == 0:
            cm.__exit__(type(exc), exc, exc.__traceback__)
        raise
    if comm.rank == 0:
        cm.__exit__(None, None, None)
    comm.barrier()


@contextlib.contextmanager
def atomic_file(path: Path):
    """Yield a temporary path beside ``path`` (same suffix); it replaces ``path`` when the
    block succeeds, so a reader never sees a half-written file."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    with atomic_file(path) as tmp:
        tmp.write_text(text)


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v


def write_json(path: Path, data: dict) -> None:
    write_text(path, json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")


def write_columns_csv(path: Path, columns: dict[str, np.ndarray | None], n: int | None = None) -> None:
    """CSV with one column per key (full repr: reading it back is exact); a None column is empty."""
    names = list(columns)
    n = n if n is not None else max(len(v) for v in columns.values() if v is not None)
    cols = [None if v is None else np.asarray(v, float) for v in columns.values()]
    lines = [",".join(names)] + [",".join("" if c is None else repr(float(c[i])) for c in cols) for i in range(n)]
    write_text(path, "\n".join(lines) + "\n")


def read_columns_csv(path: Path) -> dict[str, np.ndarray | None]:
    """The columns of a CSV written by :func:`write_columns_csv` (an all-empty column: None)."""
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in rows[0]:
        vals = [r[k] for r in rows]
        out[k] = None if all(v == "" for v in vals) else np.array([float(v) for v in vals])
    return out


# -- the identity of a result ---------------------------------------------------------

def resume_key(case: Case, method: str) -> str:
    """Hash of the validated case, the content of its table files and the method: two runs
    with the same key are the same computation."""
    tables = {}  # the files a case reads (inlet tables, a mesh file), by content
    for path in (getattr(case.inlet.velocity, "file", None), getattr(case.inlet.concentration, "file", None),
                 case.numerics.mesh):
        if path is not None:
            tables[str(path)] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    text = json.dumps({"case": case.model_dump(mode="json"), "tables": tables, "method": method}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# -- writing and reading a Solution ---------------------------------------------------

def _utc_start(started: float | None) -> datetime | None:
    """The UTC wall-clock time of a perf_counter() reading (the run's start)."""
    if started is None:
        return None
    return datetime.now(UTC) - timedelta(seconds=time.perf_counter() - started)


def write_run(sol: Solution, target: Path, force: bool = False, comm=None, started: float | None = None) -> dict:
    """Write ``sol`` (a converged solve) into the run folder ``target``; returns its summary.

    Collective under MPI: every rank writes the ParaView files, rank 0 the rest.
    ``started``: perf_counter() at the start of the run, for ``wall_time_total_s``."""
    # on every rank: a non-finite result fails on all of them
    summary = dict(sol.summary) if sol.summary is not None else summary_of(sol)
    summary["resume_key"] = resume_key(sol.case, sol.method)
    summary["provenance"] = provenance(comm.size if comm is not None else 1, started=_utc_start(started))
    with collective_run_dir(Path(target), force, comm) as tmp:
        files = sol.write_fields(tmp) if sol.write_fields is not None else []
        if comm is None or comm.rank == 0:
            _write_arrays(sol, tmp)
            write_columns_csv(tmp / PROFILES, sol.profiles.columns())
            summary["fields"] = files + [FIELDS]
            mixture = sol.model.mixture if sol.model is not None else None
            summary["field_units"] = field_units(sol.scene, sol.case.model.transport,
                                                 mixture.names if mixture is not None else ())
            if started is not None:
                summary["wall_time_total_s"] = time.perf_counter() - started
            write_json(tmp / SUMMARY, summary)
    return summary


def write_solution(sol: Solution, target: Path, force: bool = False, comm=None) -> Path:
    """Solution.write: ``sol`` into the run folder ``target`` (runs/folder.write_run); returns it."""
    write_run(sol, target, force, comm)
    return Path(target)


def write_failed(sol: Solution, target: Path, error: Exception, comm=None) -> Path:
    """The last state of a failed solve, for inspection, in ``<target>.FAILED`` (never a result)."""
    target = Path(target)
    failed = target.parent / f"{target.name}.FAILED"
    with collective_run_dir(failed, True, comm) as tmp:
        if sol.write_fields is not None:
            sol.write_fields(tmp)
        if comm is None or comm.rank == 0:
            _write_arrays(sol, tmp)
            write_json(tmp / SUMMARY, {"converged": False, "error": str(error), "scene": sol.scene,
                                       "method": sol.method, **sol.stats,
                                       "provenance": provenance(comm.size if comm is not None else 1)})
    return failed


def _write_arrays(sol: Solution, folder: Path) -> None:
    """fields.npz: the structured nodal arrays x, xi, h, u (and with species f_<name> of every species,
    f a binary's heavy fraction) on the solver's grid."""
    np.savez_compressed(folder / FIELDS, x=sol.x, xi=sol.xi, h=sol.h, **sol.fields)


def read_summary(folder: Path) -> dict:
    """summary.json of a run folder (without loading its arrays)."""
    path = Path(folder) / SUMMARY
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"run folder {folder} has no {SUMMARY}: it is not a finished run") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} cannot be read ({exc}): rerun the case") from None


def read_run(folder: Path) -> Solution:
    """A finished run folder back into a Solution (``summary`` set, ``case`` None)."""
    folder = Path(folder)
    for name in (SUMMARY, PROFILES, FIELDS):
        if not (folder / name).is_file():
            raise InputError(f"run folder {folder} has no {name}: it is not a finished run "
                             "(run the case first, or check the path)")
    try:
        summary = json.loads((folder / SUMMARY).read_text())
        cols = read_columns_csv(folder / PROFILES)
        with np.load(folder / FIELDS) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"run folder {folder} cannot be read ({exc}): rerun the case") from None
    species = summary.get("species") if isinstance(summary.get("species"), dict) else None
    names = tuple(species) if species else None
    ratios = tuple(float(e["density_ratio"]) for e in species.values()) if species else None
    profiles = Profiles.from_columns(cols, names, ratios)
    x, xi, h = arrays.pop("x"), arrays.pop("xi"), arrays.pop("h")
    return Solution(method=summary.get("method"), scene=summary.get("scene"), x=x, xi=xi, h=h, fields=arrays,
                    profiles=profiles, summary=summary)
