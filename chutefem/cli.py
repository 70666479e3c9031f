"""Command line (typer): the commands only parse, call runs/ and print.

- ``chutefem run CASE [--method fem|marching|baseline]``: solve, write the run folder;
- ``chutefem validate CASE...``: check case (and sweep) files without solving;
- ``chutefem limit CASE``: the fully developed state the case tends to;
- ``chutefem compare CASE``: FEM against marching, station by station;
- ``chutefem sweep SWEEP``: a base case times a grid of overrides, resumable;
- ``chutefem study CASE``: a convergence study, error against wall time, resumable;
- ``chutefem mesh CASE``: the mesh a case is solved on, as a gmsh file (``numerics.mesh`` reads one);
- ``chutefem sensitivity CASE --wrt KEY``: exact derivatives of the profiles (FEM);
- ``chutefem calibrate CASE --data FILE --fit KEY``: a least-squares fit of parameters to profiles.

Every command turns a :class:`~chutefem.errors.ChutefemError` into a
one-paragraph message on stderr and its exit code (2: input, 1: solver);
Ctrl-C exits 130 and leaves no result folder behind (see runs/folder.py).
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import textwrap
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from .errors import ChutefemError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="chutefem: steady 2D dense binary granular chute flows (mu(I) rheology + segregation).",
)
out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)

CaseArg = Annotated[Path | None, typer.Argument(help="case file (YAML); omitted: the built-in default case")]
SetOpt = Annotated[
    list[str] | None, typer.Option("--set", help="override a field: key.path=value (repeatable)")
]
OutOpt = Annotated[Path | None, typer.Option("--out", help="output folder (default runs/<name>/<method>/)")]
ForceOpt = Annotated[bool, typer.Option("--force", help="replace an existing output folder")]


def _print_version(value: bool) -> None:
    if value:
        from . import __version__

        out.print(f"chutefem {__version__}")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool, typer.Option("--version", callback=_print_version, is_eager=True, help="print the version and exit")
    ] = False,
) -> None:
    """chutefem: steady 2D dense binary granular chute flows (mu(I) rheology + segregation)."""


def _fail(message: str, code: int) -> None:
    # markup=False: messages quote the schema's descriptions in [brackets], which rich would take for style tags
    err.print(textwrap.fill(message, width=100, break_long_words=False, break_on_hyphens=False), style="red",
              markup=False)
    raise typer.Exit(code)


def guarded(fn):
    """Map chutefem errors to messages and exit codes; no traceback for users."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        # Ctrl-C inside a PETSc callback comes back wrapped in a PETSc error:
        # remember that it happened, so it is reported as an interrupt anyway
        interrupted = []

        def on_sigint(signum, frame):
            interrupted.append(True)
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGINT, on_sigint)
        try:
            return fn(*args, **kwargs)
        except ChutefemError as exc:
            msg = f"error: {exc}"
            failed = getattr(exc, "failed_dir", None)
            if failed is not None:
                msg += f" The last state is kept for inspection in {failed} (not a result)."
            _fail(msg, exc.exit_code)
        except KeyboardInterrupt:
            _fail("interrupted: no result was written (partial output removed).", 130)
        except typer.Exit:
            raise
        except Exception as exc:  # a bug in chutefem, not the user's fault
            if interrupted:
                _fail("interrupted: no result was written (partial output removed).", 130)
            if os.environ.get("CHUTEFEM_DEBUG"):
                raise
            _fail(
                f"internal error ({type(exc).__name__}: {exc}). This is a bug in chutefem; rerun with "
                "CHUTEFEM_DEBUG=1 for the traceback and report it with the case file.",
                1,
            )
        finally:
            signal.signal(signal.SIGINT, previous)

    return wrapper


@app.command()
@guarded
def validate(
    cases: Annotated[list[Path], typer.Argument(help="one or more case files")],
    set_: SetOpt = None,
) -> None:
    """Check case files without solving (schema, scene rules, flowing window)."""
    from .loading import load_case, read_case_dict
    from .runs.sweep import load_sweep

    for path in cases:
        raw = read_case_dict(path)
        if isinstance(raw, dict) and "grid" in raw and "base" in raw:  # a sweep file: check every point
            spec, _, _, points = load_sweep(path)
            out.print(f"{path}: valid sweep '{spec.name}' ({len(points)} points, method {spec.method})")
            continue
        case = load_case(path, set_ or [])
        case.check_flowing_window()
        notes = []
        if case.scene == "flow":
            notes.append("material.b and material.c are not used by scene 'flow'")
        note = f"; note: {'; '.join(notes)}" if notes else ""
        out.print(f"{path}: valid ({case.scene} scene '{case.name}')" + note)


@app.command()
@guarded
def limit(case_file: CaseArg = None, out_dir: OutOpt = None, set_: SetOpt = None, force: ForceOpt = False) -> None:
    """Print and write the fully developed state the case tends to."""
    from .loading import load_case
    from .runs.dispatch import write_limit

    case = load_case(case_file, set_ or [])
    target, state = write_limit(case, out_dir, force)
    for k, v in state.summary().items():
        out.print(f"  {k:12s} = {v:.10g}")
    out.print(f"fully developed state written to {target}/ (summary.json, profiles.csv)")


@app.command()
@guarded
def mesh(
    case_file: CaseArg = None,
    out_path: Annotated[Path | None, typer.Option("--out", help="the .msh file (default meshes/<name>.msh)")] = None,
    set_: SetOpt = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing mesh file")] = False,
) -> None:
    """Write the mesh a case is solved on as a gmsh file (run a case on it with numerics.mesh)."""
    from .loading import load_case
    from .runs.dispatch import write_case_mesh

    case = load_case(case_file, set_ or [])
    target, grid = write_case_mesh(case, out_path, force)
    out.print(f"mesh {grid.label} (nx x nxi) of [0, {grid.length:g}] x [0, 1] written to {target}; "
              f"solve on it with --set numerics.mesh={target}")


@app.command()
@guarded
def run(
    case_file: CaseArg = None,
    out_dir: OutOpt = None,
    method: Annotated[str, typer.Option(help="fem (default) | marching | baseline (the paper's Algorithm 1)")] = "fem",
    set_: SetOpt = None,
    force: ForceOpt = False,
) -> None:
    """Solve a case and write summary.json, profiles.csv and ParaView fields."""
    from .loading import load_case
    from .runs.dispatch import run_case

    case = load_case(case_file, set_ or [])
    target = run_case(case, method, out_dir, force, log=out.print)
    out.print(f"outputs written to {target}/")


@app.command()
@guarded
def compare(
    case_file: CaseArg = None,
    set_: SetOpt = None,
    reuse: Annotated[bool, typer.Option(
        "--reuse", help="reuse runs/<name>/{fem,marching} when they hold this very case (else solve)")] = False,
    tol_rel: Annotated[float | None, typer.Option("--tol-rel", help="max relative difference in h, v_avg")] = None,
    tol_abs: Annotated[float | None, typer.Option("--tol-abs", help="max absolute difference in y_com, fields")] = None,
) -> None:
    """Solve with FEM and marching and tabulate their differences (exit 1 beyond tolerance)."""
    from .loading import load_case
    from .runs.compare import compare_case
    from .runs.difference import RELATIVE

    case = load_case(case_file, set_ or [])
    report, ok = compare_case(case, reuse, tol_rel, tol_abs, log=out.print)
    out.print(f"FEM {report['resolution']['fem']}  vs  marching {report['resolution']['marching']}")
    out.print("at x = 0.1 L, 0.25 L, 0.5 L, L (the tolerances apply here):")
    for k, v in report["differences"].items():
        out.print(f"  {k:12s} {'max rel' if k in RELATIVE else 'max abs'} difference {v:.3e}")
    out.print("over the whole chute (every FEM column; information):")
    for k, v in report["differences_whole_chute"].items():
        name = k.removesuffix("_all_x")
        out.print(f"  {name:12s} {'max rel' if name in RELATIVE else 'max abs'} difference {v:.3e}")
    out.print(f"written to runs/{case.name}/compare/ (compare.json, compare.csv)")
    if not ok:
        _fail("differences exceed the given tolerance (see the table above).", 1)


@app.command()
@guarded
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="sweep file (YAML: name, base, method, grid)")],
    out_dir: Annotated[Path | None, typer.Option("--out", help="output folder (default runs/sweeps/<name>/)")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="parallel processes on this machine")] = 1,
    cold: Annotated[bool, typer.Option("--cold",
        help="solve every point from the beginning (default: from its nearest solved neighbour's state)")] = False,
) -> None:
    """Run a parameter sweep, resumably; under mpiexec the points spread over ranks."""
    from .runs.sweep import run_sweep

    root = _is_root()
    target = run_sweep(sweep_file, out_dir, jobs, progress=_progress_bar("sweep") if root else None,
                       log=out.print if root else (lambda *a, **k: None), cold=cold)
    if target is not None and _is_root():
        out.print(f"sweep results written to {target}/results.csv (one folder per point)")


@app.command()
@guarded
def study(
    case_file: CaseArg = None,
    out_dir: Annotated[Path | None, typer.Option("--out", help="output folder (default runs/<name>/study/)")] = None,
    levels: Annotated[int | None, typer.Option("--levels", min=2,
        help="levels per series (default: fem 3, marching 4)")] = None,
    methods: Annotated[str, typer.Option("--methods",
        help="comma list of series: fem, fem-p2, fem-supg, fem-galerkin, fem-logit, marching, "
             "marching-dx")] = "fem,marching",
    reference: Annotated[str, typer.Option("--reference",
        help="marching (a finer marching solve) | richardson | a run folder")] = "marching",
    reference_nxi: Annotated[int | None, typer.Option("--reference-nxi", min=2,
        help="nxi of the marching reference (default 4 x the finest marching level)")] = None,
    richardson_order: Annotated[float, typer.Option("--richardson-order",
        help="order assumed by --reference richardson")] = 2.0,
    fem_coarse: Annotated[str | None, typer.Option("--fem-coarse",
        help="coarsest FEM mesh NXxNXI (default: the case's mesh / 2)")] = None,
    marching_coarse: Annotated[int | None, typer.Option("--marching-coarse", min=2,
        help="coarsest marching nxi (default: the case's nxi)")] = None,
    marching_grading: Annotated[float | None, typer.Option("--marching-grading", min=1.0,
        help="surface grading of marching runs (default: 30 for binary scenes on uniform case cells)")] = None,
    marching_dx0: Annotated[float | None, typer.Option("--marching-dx0", min=0.0,
        help="coarsest fixed step of the marching-dx series (default h0/10)")] = None,
    set_: SetOpt = None,
    force: Annotated[bool, typer.Option("--force", help="rerun every level (default: reuse finished ones)")] = False,
) -> None:
    """Convergence study: the case on a ladder of resolutions per method, error against wall time (resumable)."""
    from .loading import load_case
    from .runs.study import StudySpec, markdown_table, orders_table, run_study

    spec = StudySpec.from_options(methods=methods, levels=levels, reference=reference, reference_nxi=reference_nxi,
                                  richardson_order=richardson_order, fem_coarse=fem_coarse,
                                  marching_coarse=marching_coarse, marching_grading=marching_grading,
                                  marching_dx0=marching_dx0)
    case = load_case(case_file, set_ or [])
    result = run_study(case, spec, out_dir, force, progress=_progress_bar("study"), log=out.print)
    out.print("observed orders between successive levels:")
    for line in orders_table(result):
        out.print("  " + line, markup=False)
    out.print(markdown_table(result), markup=False)
    out.print(f"study written to {result.out}/ (study.csv, study.json, work_precision.png, error_vs_resolution.png)")
    if result.failed:
        _fail(f"{len(result.failed)} level(s) failed: {', '.join(result.failed)} "
              "(their logs are beside their folders); "
              "the table has the others. Rerun the same command to retry them.", 1)


WrtOpt = Annotated[list[str] | None, typer.Option(
    "--wrt", help="a parameter to differentiate with respect to (repeatable): material.*, chute.theta_deg, "
    "inlet.height, inlet.velocity.mean, inlet.concentration.value, base.slip_velocity")]


@app.command()
@guarded
def sensitivity(
    case_file: CaseArg = None,
    wrt: WrtOpt = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="output folder (default runs/<name>/sensitivity/)")] = None,
    mode: Annotated[str, typer.Option(
        help="auto (fewer linear solves) | forward (one solve per parameter) | adjoint (one per output)")] = "auto",
    set_: SetOpt = None,
    force: ForceOpt = False,
) -> None:
    """Exact derivatives of h, v_avg, y_com at x = 0.1 L, 0.25 L, 0.5 L, L with respect to case parameters (FEM)."""
    from .loading import load_case
    from .runs.sensitivity import run_sensitivity

    case = load_case(case_file, set_ or [])
    root = _is_root()
    target, result = run_sensitivity(case, wrt or [], out_dir, force, mode, log=out.print if root else _silent)
    if root:
        cost = result["cost"]
        d = cost["derivatives"]
        out.print(f"{len(result['parameters'])} parameter(s), {result['mode']} mode: {d['solves']} solve(s), "
                  f"{d['transposed_solves']} transposed, {d['krylov_iterations']} GMRES iterations, "
                  f"{d['factorisations']} factorisation(s), {d['wall_s']:.2f} s "
                  f"(the solve: {cost['solve']['wall_s']:.2f} s; form compilation {d['compile_s']:.2f} s)")
        outlet = [r for r in result["rows"] if r["x"] == case.chute.length]
        for r in outlet:
            out.print(f"  d {r['quantity']:7s}(L) / d {r['parameter']:26s} = {r['derivative']: .6e}")
        out.print(f"written to {target}/ (sensitivity.csv, sensitivity.json)")


@app.command()
@guarded
def calibrate(
    case_file: CaseArg = None,
    data: Annotated[Path | None, typer.Option(
        "--data", help="CSV with the columns quantity,x,value[,sigma] (quantity: h, v_avg, ycom_H, ycom_L, dycom)",
    )] = None,
    fit: Annotated[list[str] | None, typer.Option(
        "--fit", help="a parameter to fit (repeatable), e.g. --fit material.a --fit material.c")] = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="output folder (default runs/<name>/calibration/)")] = None,
    max_evaluations: Annotated[int | None, typer.Option(
        "--max-evaluations", min=1, help="solves least_squares may ask for (default 100 per parameter)")] = None,
    set_: SetOpt = None,
    force: ForceOpt = False,
) -> None:
    """Fit case parameters to measured profiles: bounded least squares with the exact Jacobian (FEM)."""
    from .errors import InputError
    from .loading import load_case
    from .runs.calibration import run_calibration

    if data is None:
        raise InputError("calibrate needs --data FILE.csv (columns quantity,x,value and optionally sigma)")
    case = load_case(case_file, set_ or [])
    root = _is_root()
    target, result = run_calibration(case, data, fit or [], out_dir, force, log=out.print if root else _silent,
                                     comm=None, max_nfev=max_evaluations)
    if root:
        for k, v in result["fitted"].items():
            se = result["stderr"][k]
            out.print(f"  {k:26s} {result['initial'][k]:.6g} -> {v:.10g}"
                      + (f" +- {se:.3g}" if se is not None else " (standard error undefined)"))
        out.print(f"cost {result['initial_cost']:.4g} -> {result['cost']:.4g} in {result['iterations']} iterations, "
                  f"{result['solves']} solves ({len(result['failed_solves'])} failed), "
                  f"{result['wall_time_s']:.1f} s; converged: {result['converged']} ({result['message']})")
        out.print(f"written to {target}/ (calibration.json, {result['figure']}, {result['run']}/)")
        if not result["converged"]:
            _fail("the fit did not converge (see calibration.json: message, failed_solves); the best point is kept.", 1)


def _silent(*args, **kwargs) -> None:
    """The log of ranks other than 0."""


def _is_root() -> bool:
    try:
        from mpi4py import MPI

        return MPI.COMM_WORLD.rank == 0
    except ImportError:  # pragma: no cover
        return True


def _progress_bar(label: str):
    """A rich progress bar over runs (already finished ones count as done); the
    callback it yields takes (name, status), a "running" status does not advance."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    class _Bar:
        def __init__(self, total: int, done: int):
            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeElapsedColumn(), console=err)
            self.total, self.done = total, done

        def __enter__(self):
            self.bar.__enter__()
            task = self.bar.add_task(label, total=self.total, completed=self.done)

            def report(name: str, status: str):
                self.bar.update(task, advance=0 if status == "running" else 1, description=f"{name}: {status}")

            return report

        def __exit__(self, *exc):
            return self.bar.__exit__(*exc)

    return _Bar


def main() -> None:
    app(prog_name="chutefem")


if __name__ == "__main__":
    sys.exit(main())
