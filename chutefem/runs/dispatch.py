"""What the commands do, as plain functions (the CLI only parses and prints).

``solve`` picks the solver of a method and returns its Solution; ``run_case`` solves
and writes the run folder (runs/folder.py). The FEM's start on a coupled case is the
marching solution, handed in from here (``marching_start``) so that fem/ and marching/
never import each other: the cross-check stays independent.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

from ..case_model import build_model
from ..errors import ChutefemError, InputError, SolverError
from ..model.chute import ChuteModel
from ..model.limits import FullyDevelopedState, fully_developed
from ..schema import Case
from ..solution import Solution
from .folder import (
    atomic_run_dir,
    check_target,
    default_run_dir,
    write_columns_csv,
    write_failed,
    write_json,
    write_run,
    write_solution,
)
from .summary import summary_of

METHODS = ("fem", "marching", "baseline")
RENAMED = {"paper": "baseline"}  # old spelling -> new: refused with a hint
# methods that implement model.transport = conservative (the baseline is the paper's model only)
CONSERVATIVE_METHODS: tuple[str, ...] = ("fem", "marching")
# methods that implement numerics.surface_closure = zero_flux (docs/surface-closure.md)
ZERO_FLUX_METHODS: tuple[str, ...] = ("marching",)
# methods that solve mixtures of more than two species (the baseline is the paper's binary algorithm)
MIXTURE_METHODS: tuple[str, ...] = ("fem", "marching")


def quiet(*args, **kwargs) -> None:
    """A log that prints nothing."""


def check_method(method: str, case: Case | None = None, option: str = "--method") -> None:
    """An InputError unless ``method`` is known (and, given ``case``, implements its transport and
    surface closure)."""
    if method in RENAMED:
        raise InputError(f"{option} {method!r} is now called {RENAMED[method]!r} (the paper's Algorithm 1, "
                         f"re-implemented as a baseline): use {option} {RENAMED[method]}")
    if method not in METHODS:
        raise InputError(f"{option} {method!r} is not known; use one of {', '.join(METHODS)}")
    if case is not None and case.model.transport != "paper" and method not in CONSERVATIVE_METHODS:
        raise InputError(
            f"model.transport = '{case.model.transport}' is not available with {option} {method}: "
            f"use {option} {' or '.join(CONSERVATIVE_METHODS)}, or transport 'paper'"
        )
    n_species = len(case.material.species) if case is not None and case.material.species is not None else 2
    if case is not None and case.has_species and n_species > 2 and method not in MIXTURE_METHODS:
        raise InputError(
            f"material.species lists {n_species} species, and {option} {method} (the paper's Algorithm 1) solves "
            f"binary mixtures only: use {option} {' or '.join(MIXTURE_METHODS)}"
        )
    if case is not None and case.numerics.surface_closure != "trace" and method not in ZERO_FLUX_METHODS:
        raise InputError(
            f"numerics.surface_closure = '{case.numerics.surface_closure}' is not available with {option} {method}: "
            f"use {option} {' or '.join(ZERO_FLUX_METHODS)}, or remove the key (closure 'trace', the default). "
            "Both closures converge to the same solution (docs/surface-closure.md); zero_flux is a cross-check"
        )


def solve(case: Case, method: str, log: Callable = print, comm=None, warm: list[dict] | None = None,
          model: ChuteModel | None = None) -> Solution:
    """Solve ``case`` with ``method``; ``comm`` (MPI) for the FEM; ``warm``: the ``state``s of
    neighbouring cases' Solutions by the same method, tried first in turn (the FEM; the
    marching solvers march from the inlet and take none); ``model``: the case's model, if built
    already (case_model.build_model, which refuses a case outside the flowing window)."""
    check_method(method, case)
    model = model if model is not None else build_model(case)
    # solvers are imported here: the marching solver must not pay for dolfinx
    if method == "fem":
        from ..fem.solve import solve as solve_fem

        start = marching_start(case, model, log)
        sol = solve_fem(case, model, comm, log=log, start=start, warm=warm)
        if case.scene == "coupled" and case.numerics.cross_check:
            cross_check(sol, start, comm)
    elif method == "marching":
        from ..marching.solve import solve as solve_marching

        sol = solve_marching(case, model, log)
    else:
        from ..marching.baseline import solve as solve_baseline

        sol = solve_baseline(case, model, log)
    return finished(sol)


def finished(sol: Solution) -> Solution:
    """A converged solve with its summary (runs/summary.py) and its writer (Solution.write)."""
    return dataclasses.replace(sol, summary=summary_of(sol), writer=write_solution)


def run_case(case: Case, method: str, out_dir: Path | None, force: bool, log: Callable = print, comm=None) -> Path:
    """Solve ``case`` with ``method`` into ``out_dir`` (default runs/<name>/<method>/)."""
    return run_case_state(case, method, out_dir, force, log, comm)[0]


def run_case_state(case: Case, method: str, out_dir: Path | None, force: bool, log: Callable = print, comm=None,
                   warm: list[dict] | None = None) -> tuple[Path, dict | None]:
    """``run_case`` from ``warm`` (neighbours' states, see ``solve``): (the run folder, the
    solution's ``state``, a start for the next neighbours)."""
    started = time.perf_counter()
    check_method(method, case)
    model = build_model(case)
    if method == "fem" and comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    root = comm is None or comm.rank == 0
    say = log if root else quiet
    target = Path(out_dir) if out_dir is not None else default_run_dir(case.name, method)
    check_target(target, force, comm)  # before any solve
    try:
        sol = solve(case, method, log=say, comm=comm, warm=warm, model=model)
    except SolverError as exc:
        state = getattr(exc, "last_state", None)
        if state is not None:
            exc.failed_dir = write_failed(state, target, exc, comm)
        raise
    summary = write_run(sol, target, force, comm, started=started)
    for w in summary["warnings"]:
        say(f"  warning: {w}")
    say(f"  h_outlet = {summary['h_outlet']:.6g}, v_avg_outlet = {summary['v_avg_outlet']:.6g}, "
        f"flux_error = {summary['flux_error']:.1e}, wall {time.perf_counter() - started:.1f} s")
    return target, sol.state


def cross_check(sol: Solution, start, comm=None) -> None:
    """Put the FEM solution's difference from the marching solution at its own nxi into its stats
    (summary.json ``marching_difference``, runs/crosscheck.py); the marching solve the FEM's start
    made at that nxi is reused (``start`` caches per nxi: a coupled solve's first start is at the
    case's nxi, fem/strategy.py). Rank 0 solves, every rank gets the record."""
    from .crosscheck import marching_difference

    record = None
    if comm is None or comm.rank == 0:
        nxi = sol.case.numerics.nxi
        reused = start.has(nxi)
        march = start(nxi)
        record, warnings = marching_difference(sol, march, reused, start.error(nxi))
        record["warnings"] = warnings
    if comm is not None and comm.size > 1:
        record = comm.bcast(record, root=0)
    sol.stats["marching_difference"] = record


# The FEM's start marches with loose step control: BDF2 steps to a local error of START_RTOL, at
# most START_MAX_STEP L long (the marching method's own defaults are 1e-6 and L/200)
START_RTOL = 1e-3
START_MAX_STEP = 1.0 / 100


def marching_start(case: Case, model: ChuteModel, log: Callable = print) -> Callable[[int], Solution | None]:
    """The FEM's start provider: nxi -> the marching solution of ``case`` with nxi cells per
    column (None when the marching solver fails on it), solved once per nxi, with the step
    control START_RTOL and START_MAX_STEP.

    The marching method converges on every row of the stiff-case matrix (inlets far from
    equilibrium, r = 10, both ends of the flowing window) where Newton from the naive start
    does not. Called on rank 0 only (fem/strategy.py broadcasts what it makes of it).

    Why loose steps: a start only has to be within Newton's reach, and the cross-check (which
    reuses it) compares the discretisations across the layer, whose difference is far above this
    march's step error; ~120 steps instead of 300-600 (docs/numerics.md, "The marching start")."""
    from ..marching.solve import solve as solve_marching

    cache: dict[int, Solution | None] = {}
    errors: dict[int, str] = {}

    def start(nxi: int) -> Solution | None:
        if nxi not in cache:
            try:
                cache[nxi] = solve_marching(case, model, quiet, n=nxi, rtol=START_RTOL,
                                            dx_max=START_MAX_STEP * case.chute.length)
            except ChutefemError as exc:
                log(f"  marching start unavailable: {exc}")
                cache[nxi], errors[nxi] = None, str(exc)
        return cache[nxi]

    start.has = lambda nxi: nxi in cache  # solved already (the cross-check reuses it)
    start.error = lambda nxi: errors.get(nxi)
    return start


def write_limit(case: Case, out_dir: Path | None = None, force: bool = False) -> tuple[Path, FullyDevelopedState]:
    """Compute the fully developed state and write summary.json + profiles.csv (across the layer)."""
    state = fully_developed(build_model(case))
    target = Path(out_dir) if out_dir is not None else default_run_dir(case.name, "limit")
    basis = {"coupled": "inlet fluxes (Q, Q_H)" if case.material.species is None else "inlet fluxes (Q and every "
             "species')", "segregation": "inlet mass flux Q"}.get(case.scene, "inlet mass flux Q")
    # the field file's names (docs/usage.md): the shear rate is gamma_dot there and here
    columns = {("gamma_dot" if k == "gd" else k): v for k, v in state.profiles.items()}
    if state.ycom_inf is not None:  # the fractions by species name (a binary keeps f, the heavy fraction)
        columns.update(state.fraction_profiles())
    with atomic_run_dir(target, force) as tmp:
        write_json(tmp / "summary.json", {
            "case": case.model_dump(mode="json"), "scene": case.scene, "method": "limit", "basis": basis,
            **state.summary(),
        })
        write_columns_csv(tmp / "profiles.csv", columns)
    return target, state


def write_case_mesh(case: Case, out: Path | None = None, force: bool = False) -> tuple[Path, object]:
    """Write the grid ``case`` is solved on as a gmsh file (default meshes/<name>.msh); refuses to
    replace an existing file unless ``force``. Returns (path, grid)."""
    from ..grids import case_grid, write_msh
    from .folder import atomic_file

    target = Path(out) if out is not None else Path("meshes") / f"{case.name}.msh"
    if target.suffix != ".msh":
        raise InputError(f"--out {target}: a gmsh mesh file ends in .msh")
    if target.exists() and not force:
        raise InputError(f"mesh file {target} already exists. Pass --force to replace it, or choose another --out.")
    grid = case_grid(case)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(target) as tmp:
            write_msh(grid, tmp)
    except OSError as exc:
        raise InputError(f"cannot write the mesh file {target}: {exc.strerror or exc}. Choose another --out.") from None
    return target, grid
