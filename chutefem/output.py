"""Run folders that are complete or absent: never a half-written result.

A run writes into a hidden temporary folder beside its target and renames it
into place only when everything is written, so an interrupted or failed run
leaves no folder that looks finished. An existing result is never silently
overwritten (``force=True`` replaces it). A failed solve may keep its last
state for inspection under ``<target>.FAILED``, a name no reader takes for a
result.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from .errors import ChutefemError, InputError

SUMMARY = "summary.json"


def default_run_dir(case_name: str, method: str, root: Path | str = "runs") -> Path:
    return Path(root) / case_name / method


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
def atomic_run_dir(target: Path, force: bool = False, keep_failed: bool = False):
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
    except BaseException as exc:
        failed = parent / f"{target.name}.FAILED"
        if keep_failed and isinstance(exc, ChutefemError) and any(tmp.iterdir()):
            shutil.rmtree(failed, ignore_errors=True)
            tmp.rename(failed)
            exc.failed_dir = failed  # type: ignore[attr-defined]
        else:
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
def collective_run_dir(target: Path, force: bool, comm):
    """:func:`atomic_run_dir` for MPI: rank 0 owns the folder, every rank writes into it."""
    if comm.size == 1:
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
    Path(path).write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")


def write_columns_csv(path: Path, columns: dict[str, np.ndarray | None], n: int | None = None) -> None:
    """CSV with one column per key; a None column is written empty."""
    names = list(columns)
    n = n if n is not None else max(len(v) for v in columns.values() if v is not None)
    cols = [None if v is None else np.asarray(v, float) for v in columns.values()]
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for i in range(n):
            fh.write(",".join("" if c is None else repr(float(c[i])) for c in cols) + "\n")
