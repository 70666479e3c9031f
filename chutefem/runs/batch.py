"""The one batch engine under study and sweep: many runs, resumable, serial or in parallel.

A :class:`Job` is one run: a validated case, a method and its run folder. Before
running, every job's folder is inspected (``state``): *finished* when its summary.json
carries the job's resume key (runs/folder.resume_key: the case's content, its table
files' content and the method), *stale* when it holds a result for another case or
method (named in the log, then recomputed: a resume never returns a result for a
different case), else *missing*. ``run_jobs`` runs what is not finished with a runner:

- ``run_here``: in this process, serially on its own MPI rank (sweeps; under
  ``mpiexec -n N`` rank 0 hands out jobs through mpi4py.futures, ``--jobs`` > 1 uses
  a process pool on this machine);
- ``run_child``: a child ``chutefem run`` whose wall time and peak memory are its own
  (studies: ``os.wait4``), recorded in ``<folder>.process.json`` beside the folder.

Nothing under an existing batch folder is replaced without being asked (``check_reuse``,
before any solve): a batch into a folder that exists needs ``reuse`` (keep the finished
jobs, solve the missing ones; a killed batch resumes this way) or ``force`` (solve every
job again; with ``reuse``, only those holding another case). A job whose folder holds a
result for another case is replaced only with ``force``. A resumed batch never mistakes a
half-written folder (runs/folder.py) for a finished one.

Neighbours: jobs that carry a ``point`` (their position in a sweep's grid, in grid steps)
run in an order that walks the grid (``run_jobs(..., neighbours=True)``): the next job is
the one nearest to a point solved in this batch, and it starts from that point's
converged state (the runner's record carries the Solution's ``state``; the FEM tries it
first and falls back to its cold strategy, fem/strategy.py). With several workers
(``--jobs N``, MPI ranks) the first N jobs start cold, spread over the grid (each next
seed the point farthest from those running); every later job goes to the next free
worker with the state of the nearest finished point, which crosses to the worker with
the job (pickled: a few arrays). A job gets the states of its NEIGHBOURS nearest solved
points and tries them in turn before its cold strategy: a state one grid step away can fail
where the next-nearest converges. A resumed (finished) point has no state in memory and starts
nobody. A warm start changes the path, not the result: the solution is the same discrete
solution to Newton's tolerance (tests/test_sweep_warm.py). Once NEIGHBOUR_MISSES jobs in a row
found no start in their neighbours' states, the batch's remaining jobs start cold, so that a grid
whose neighbours never help (a flow scene's theta sweep over a long chute) costs little more
than ``--cold`` (docs/design-notes.md, "Sweeps", has the cases).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, as_completed, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..errors import ChutefemError, InputError
from ..schema import Case
from .folder import SUMMARY, resume_key, write_json


@dataclass(frozen=True)
class Job:
    name: str  # for progress and tables
    case: Case
    method: str
    folder: Path
    point: tuple[float, ...] | None = None  # its place in a sweep's grid (grid steps): who its neighbours are


def state(job: Job) -> tuple[str, str | None]:
    """("finished" | "stale" | "missing", what differs when stale)."""
    path = Path(job.folder) / SUMMARY
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return "missing", None
    if stored.get("resume_key") == resume_key(job.case, job.method) and stored.get("converged"):
        return "finished", None
    return "stale", describe_change(stored, job)


def describe_change(stored: dict, job: Job) -> str:
    """What separates a stored result from ``job``: key paths with old -> new values."""
    if stored.get("method") != job.method:
        return f"method {stored.get('method')} -> {job.method}"
    if "resume_key" not in stored:
        return "a result without a resume key (written before chutefem stored one)"
    changes = _dict_changes(stored.get("case") or {}, job.case.model_dump(mode="json"))
    return ", ".join(changes[:4]) + (f" and {len(changes) - 4} more" if len(changes) > 4 else "") if changes \
        else "the content of a file the case reads (an inlet table or the mesh)"


def _dict_changes(old: dict, new: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(old) | set(new), key=str):
        a, b, path = old.get(k), new.get(k), f"{prefix}{k}"
        if isinstance(a, dict) and isinstance(b, dict):
            out += _dict_changes(a, b, f"{path}.")
        elif a != b:
            out.append(f"{path} {a!r} -> {b!r}")
    return out


@dataclass(frozen=True)
class Existing:
    """What a batch command may do with the results already in its folder (its --reuse and --force
    flags): ``reuse`` keeps the finished ones of this very case and solves the rest, ``force``
    replaces (alone: solves every one again); neither refuses an existing folder."""

    reuse: bool = False
    force: bool = False


FRESH = Existing()  # neither flag: an existing folder is refused


def check_reuse(jobs: list[Job], root: Path, existing: Existing, what: str, unit: str = "run") -> None:
    """An InputError (before any solve) when running ``jobs`` into the batch folder ``root`` would
    replace something without ``force``: ``root`` exists and neither ``reuse`` nor ``force`` is
    given, or (``reuse`` without ``force``) a job's folder holds a result for another case."""
    root, reuse, force = Path(root), existing.reuse, existing.force
    if not root.exists() or (force and not reuse) or (root.is_dir() and not any(root.iterdir())):
        return
    states = [(job, *state(job)) for job in jobs]
    finished = sum(s == "finished" for _, s, _ in states)
    stale = [(job, change) for job, s, change in states if s == "stale"]
    named = "; ".join(f"{job.name}: {change}" for job, change in stale[:3]) + \
        (f" and {len(stale) - 3} more" if len(stale) > 3 else "")
    if not reuse:
        held = f"{finished} of {len(jobs)} {unit}s finished for this {what}" + \
            (f", {len(stale)} holding another case ({named})" if stale else "")
        raise InputError(
            f"{what} folder {root} already exists ({held}). Pass --reuse to keep the finished {unit}s and "
            f"solve the rest (a killed {what} resumes this way), --force to solve every {unit} again and replace "
            f"them, or choose another --out."
        )
    if stale and not force:
        raise InputError(
            f"{what} folder {root}: {len(stale)} {unit}(s) hold a result for another case ({named}); --reuse "
            f"keeps only results of this very case. Pass --force as well to replace them, or choose another --out."
        )


def run_jobs(jobs: list[Job], runner: Callable[..., dict], *, parallel: int = 1, force: bool = False,
             progress=None, log: Callable = lambda *a, **k: None, neighbours: bool = False) -> dict[str, dict] | None:
    """Run every job that is not finished (all with ``force``); name -> the runner's record
    ({"status": "ok" | "failed", ...}), finished ones {"status": "ok", "resumed": True}.
    None on an MPI worker rank (it served jobs and has nothing else to do).

    ``neighbours``: the jobs' ``point``s decide the order and each job's start (the module
    docstring); the runner is then called as ``runner(job, replace, start)`` and may return
    the solution's ``state`` in its record (kept here, not in the returned records)."""
    records: dict[str, dict] = {}
    todo: list[tuple[Job, bool]] = []
    for job in jobs:
        status, change = state(job)
        if status == "finished" and not force:
            records[job.name] = {"status": "ok", "resumed": True}
            continue
        if status == "stale":
            log(f"  {job.name}: its folder holds another result ({change}): recomputed")
        todo.append((job, Path(job.folder).exists()))
    with _executor(parallel) as pool, (progress or null_progress)(len(jobs), len(jobs) - len(todo)) as report:
        if pool is None:
            return None

        def finish(fut: Future, name: str) -> None:
            records[name] = fut.result()
            records[name].pop("state", None)
            report(name, records[name].get("summary_line") or records[name]["status"])

        if neighbours:
            walk(todo, runner, pool, _slots(parallel), records, report)
            return records
        pending: dict[Future, str] = {}
        for job, replace in todo:
            report(job.name, "running")
            fut = pool.submit(runner, job, replace)
            if fut.done():  # the serial executor: report each job as it ends
                finish(fut, job.name)
            else:
                pending[fut] = job.name
        for fut in as_completed(pending):
            finish(fut, pending[fut])
    return records


def walk(todo: list[tuple[Job, bool]], runner, pool, slots: int, records: dict, report) -> None:
    """Run ``todo`` on ``pool`` (``slots`` jobs at a time), each job the one nearest to a point
    solved here and started from that point's state (the module docstring)."""
    left = list(todo)
    solved: list[tuple[np.ndarray, dict]] = []  # (point, state) of the jobs solved here
    running: dict[Future, Job] = {}

    def where(job: Job) -> np.ndarray:
        return np.asarray(job.point if job.point is not None else (), dtype=float)

    def gap(a: np.ndarray, others: list[np.ndarray]) -> float:
        return min((float(np.linalg.norm(a - b)) if a.shape == b.shape else np.inf for b in others), default=np.inf)

    misses = 0  # jobs in a row whose neighbours' states were no start (the runner's "warm": False)

    def take() -> tuple[Job, bool, dict | None]:
        if solved:  # nearest to a solved point; ties: the batch's own order
            k = min(range(len(left)), key=lambda i: gap(where(left[i][0]), [p for p, _ in solved]))
        else:       # a seed: farthest from the seeds running (the first job when none runs)
            busy = [where(j) for j in running.values()]
            k = max(range(len(left)), key=lambda i: (gap(where(left[i][0]), busy), -i)) if busy else 0
        job, replace = left.pop(k)
        p = where(job)
        if misses >= NEIGHBOUR_MISSES:  # the grid's steps are too large for neighbours' starts
            return job, replace, None
        near = sorted(solved, key=lambda s: gap(p, [s[0]]))[:NEIGHBOURS]  # stable: the older first
        return job, replace, [state for _, state in near] or None

    def finish(fut: Future, job: Job) -> None:
        nonlocal misses
        rec = fut.result()
        state = rec.pop("state", None)
        if state is not None:
            solved.append((where(job), state))
        warm = rec.pop("warm", None)
        if warm is not None:
            misses = 0 if warm else misses + 1
        records[job.name] = rec
        report(job.name, rec.get("summary_line") or rec["status"])

    while left or running:
        while left and len(running) < slots:
            job, replace, start = take()
            report(job.name, "running")
            fut = pool.submit(runner, job, replace, start)
            if fut.done():  # the serial executor
                finish(fut, job)
            else:
                running[fut] = job
        if running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in done:
                finish(fut, running.pop(fut))


NEIGHBOURS = 2  # states handed to a job, nearest first (the second can rescue a point: see the docstring)
NEIGHBOUR_MISSES = 2  # after this many jobs in a row whose neighbours' states all failed, the rest start cold


def _slots(parallel: int) -> int:
    """Jobs at a time: the pool's workers, or the MPI ranks other than rank 0 (which hands out)."""
    from mpi4py import MPI

    return max(1, MPI.COMM_WORLD.size - 1) if MPI.COMM_WORLD.size > 1 else max(1, parallel)


def warm_outcome(folder: Path, start) -> bool | None:
    """Whether one of the neighbours' states ``start`` converged (the run's last stage is a
    neighbour's, summary.json); None when there were none (or the method has no stages)."""
    if not start:
        return None
    stages = json.loads((Path(folder) / SUMMARY).read_text()).get("stages")
    return None if not stages else stages[-1].get("kind") == "neighbour"


def run_here(job: Job, replace: bool, start: list[dict] | None = None) -> dict:
    """One job in this process, serially (MPI.COMM_SELF); ``replace``: its folder may be replaced;
    ``start``: neighbours' states to try first (the record carries this job's ``state``)."""
    from mpi4py import MPI

    from .dispatch import run_case_state

    try:
        folder, state = run_case_state(job.case, job.method, job.folder, force=replace, log=lambda *a, **k: None,
                                       comm=MPI.COMM_SELF, warm=start)
        return {"status": "ok", "state": state, "warm": warm_outcome(folder, start)}
    except ChutefemError as exc:
        return {"status": "failed", "error": str(exc)}
    except Exception as exc:
        return {"status": "failed", "error": f"internal error ({type(exc).__name__}: {exc})"}


def process_file(job: Job) -> Path:
    return job.folder.parent / f"{job.folder.name}.process.json"


def run_child(job: Job, replace: bool) -> dict:
    """One job in a child ``chutefem run`` (its wall time and peak resident memory are its own);
    the record is kept in ``<folder>.process.json``, the child's output in ``<folder>.log``."""
    job.folder.parent.mkdir(parents=True, exist_ok=True)
    case_file = job.folder.parent / f"{job.folder.name}.case.yaml"
    case_file.write_text(yaml.safe_dump(job.case.model_dump(mode="json"), sort_keys=False))
    log_file = job.folder.parent / f"{job.folder.name}.log"
    cmd = [sys.executable, "-m", "chutefem.cli", "run", str(case_file), "--method", job.method,
           "--out", str(job.folder)] + (["--force"] if replace else [])
    env = {k: v for k, v in os.environ.items() if k != "CHUTEFEM_DEBUG"}
    t0 = time.perf_counter()
    with open(log_file, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        code, usage = _wait(proc)
    rec = {"command": cmd, "exit_code": code, "process_wall_s": time.perf_counter() - t0,
           "process_peak_memory_mb": usage.ru_maxrss / 1024.0, "log": str(log_file)}
    if code != 0 or not (job.folder / SUMMARY).is_file():
        tail = [ln for ln in log_file.read_text().splitlines() if ln.strip()][-3:]
        return {"status": "failed", "error": " ".join(tail) or f"exit code {code}", **rec}
    write_json(process_file(job), rec)
    return {"status": "ok", "summary_line": f"{rec['process_wall_s']:.1f} s", **rec}


def _wait(proc: subprocess.Popen):
    """(exit code, rusage) of a child; Ctrl-C: the child got SIGINT too, it removes its partial folder."""
    try:
        _, status, usage = os.wait4(proc.pid, 0)
    except BaseException:
        try:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=20)
        except (subprocess.TimeoutExpired, OSError):
            proc.kill()
            proc.wait()
        raise
    code = os.waitstatus_to_exitcode(status)
    if code == 130:
        raise KeyboardInterrupt
    return code, usage


class Serial:
    """A stand-in executor that runs jobs in this process (parallel = 1)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *args):
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:
            fut.set_exception(exc)
        return fut


def _executor(parallel: int):
    import dolfinx_solver  # noqa: F401  (sets up the PETSc/MPI libraries before mpi4py)
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        # PetscInitialize (and dolfinx's start-up) are collective over COMM_WORLD:
        # do them on every rank now, or the first worker to solve waits forever
        import dolfinx  # noqa: F401
        from mpi4py.futures import MPICommExecutor
        from petsc4py import PETSc  # noqa: F401

        return MPICommExecutor(MPI.COMM_WORLD, root=0)
    if parallel > 1:
        import multiprocessing as mp

        return ProcessPoolExecutor(max_workers=parallel, mp_context=mp.get_context("spawn"))
    return Serial()


class null_progress:
    """A progress display that shows nothing (the default for library use)."""

    def __init__(self, total, done):
        pass

    def __enter__(self):
        return lambda name, status: None

    def __exit__(self, *exc):
        return False
