"""What the commands do, as plain functions (the CLI only parses and prints)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from .config import Case
from .errors import InputError
from .model.limits import FullyDevelopedState, fully_developed
from .output import atomic_run_dir, default_run_dir, write_columns_csv, write_json

METHODS = ("fem", "marching", "paper")
# methods that implement model.transport = conservative (the paper baseline is the paper's model only)
CONSERVATIVE_METHODS: tuple[str, ...] = ("fem", "marching")


def write_limit(case: Case, out_dir: Path | None = None, force: bool = False) -> tuple[Path, FullyDevelopedState]:
    """Compute the fully developed state and write summary.json + profiles.csv."""
    state = fully_developed(case)
    target = Path(out_dir) if out_dir is not None else default_run_dir(case.name, "limit")
    with atomic_run_dir(target, force) as tmp:
        write_json(tmp / "summary.json", {
            "case": case.model_dump(mode="json"), "scene": case.scene, "method": "limit",
            "basis": "inlet fluxes (Q, Q_H)" if case.scene == "coupled" else "inlet mass flux Q",
            **state.summary(),
        })
        write_columns_csv(tmp / "profiles.csv", state.profiles)
    return target, state


def run_case(case: Case, method: str, out_dir: Path | None, force: bool, log: Callable = print, comm=None) -> Path:
    """Solve ``case`` with ``method`` into ``out_dir``; ``comm`` (MPI) for the FEM."""
    if method not in METHODS:
        raise InputError(f"--method {method!r} is not known; use one of {', '.join(METHODS)}")
    case.check_flowing_window()
    if case.model.transport != "paper" and method not in CONSERVATIVE_METHODS:
        raise InputError(
            f"model.transport = '{case.model.transport}' is not available with --method {method}: "
            f"use --method {' or '.join(CONSERVATIVE_METHODS) or '(none yet)'}, or transport 'paper'"
        )
    solver = _solver(method)
    target = Path(out_dir) if out_dir is not None else default_run_dir(case.name, method)
    if method == "fem":
        return solver(case, target, force, log, comm=comm)
    return solver(case, target, force, log)


def _solver(method: str):
    # Solvers are imported lazily: the marching solver must not pay for dolfinx.
    if method == "fem":
        from .fem.run import run_fem

        return run_fem
    if method == "marching":
        from .marching.run import run_marching

        return run_marching
    from .marching.paper import run_paper

    return run_paper
