"""Command line (typer): the commands only parse, call runs/ and print.

- ``chutefem run CASE [--method fem|marching|baseline]``: solve, write the run folder;
- ``chutefem validate CASE...``: check case and sweep files without solving;
- ``chutefem limit CASE``: the fully developed state the case tends to;
- ``chutefem compare CASE``: FEM against marching, station by station;
- ``chutefem sweep SWEEP``: a base case times a grid of overrides;
- ``chutefem study CASE``: a convergence study, error against wall time;
- ``chutefem mesh CASE``: the mesh a case is solved on, as a gmsh file (``numerics.mesh`` reads one);
- ``chutefem sensitivity CASE --wrt KEY``: exact derivatives of the profiles (FEM);
- ``chutefem calibrate CASE --data FILE --fit KEY``: a least-squares fit of parameters to profiles;
- ``chutefem plot RUN...``: the overview figure of one run, or several overlaid.

Every command writes only the folder (or file) it names, by default one derived from the
case's name and its ``--set`` overrides (runs/folder.default_run_dir, variant_name), and
replaces nothing there without ``--force``. Every command turns a
:class:`~chutefem.errors.ChutefemError` into a one-paragraph message on stderr and its
exit code (2: input, 1: solver); Ctrl-C exits 130 and leaves no result folder behind
(see runs/folder.py). Help is click's plain layout (``rich_markup_mode=None``): typer's
rich panels label every flag with a type (``--force <bool>``).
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
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
    help="chutefem: steady 2D dense binary granular chute flows (mu(I) rheology + segregation).",
)
out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)

CaseArg = Annotated[Path | None, typer.Argument(
    metavar="CASE", show_default=False, help="case file (YAML); omitted: the built-in default case")]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", metavar="KEY=VALUE", show_default=False,
    help="override a field of the case, e.g. --set chute.theta_deg=29 (repeatable); the result then goes "
         "to its own folder, <method>__<overrides>_<hash>, unless --out is given")]
OutOpt = Annotated[Path | None, typer.Option(
    "--out", metavar="DIR", show_default=False, help="output folder (default runs/<name>/<method>/)")]
ForceOpt = Annotated[bool, typer.Option("--force", help="replace an existing output folder")]
ReuseOpt = Annotated[bool, typer.Option(
    "--reuse", help="keep the finished runs in an existing output folder that hold this very case (a killed "
                    "batch resumes this way) and solve only the rest")]
METHOD_CHOICES = "[fem|marching|baseline]"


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
            from .errors import clip

            _fail(
                f"internal error ({type(exc).__name__}: {clip(str(exc), 300)}). This is a bug in chutefem; rerun "
                "with CHUTEFEM_DEBUG=1 for the traceback and report it with the case file.",
                1,
            )
        finally:
            signal.signal(signal.SIGINT, previous)

    return wrapper


def _load(case_file: Path | None, set_: list[str] | None):
    from .loading import load_case

    return load_case(case_file, set_ or [])


def _variant(case, set_: list[str] | None) -> str | None:
    """The folder suffix of the case's --set overrides (runs/folder.variant_name)."""
    from .loading import override_keys
    from .runs.folder import variant_name

    return variant_name(case, override_keys(set_ or []))


def _folder(out_dir: Path | None, case, kind: str, set_: list[str] | None) -> Path:
    """--out, or runs/<name>/<kind>/ (with overrides: <kind>__<variant>)."""
    from .runs.folder import default_run_dir

    return Path(out_dir) if out_dir is not None else default_run_dir(case.name, kind, variant=_variant(case, set_))


@app.command()
@guarded
def validate(
    cases: Annotated[list[Path], typer.Argument(metavar="FILE", help="case or sweep files")],
    set_: SetOpt = None,
) -> None:
    """Check case and sweep files without solving (schema, scene rules, flowing window; every point of a sweep)."""
    from .loading import is_sweep, read_case_dict
    from .runs.sweep import load_sweep

    for path in cases:
        if is_sweep(read_case_dict(path)):
            spec, _, _, points = load_sweep(path)
            out.print(f"{path}: valid sweep '{spec.name}' ({len(points)} points, method {spec.method}; every point "
                      "checked: schema, scene rules, flowing window)")
            continue
        case = _load(path, set_)
        case.check_flowing_window()
        notes = []
        if case.scene == "flow":
            notes.append("material.b and material.c are not used by scene 'flow'")
        note = f"; note: {'; '.join(notes)}" if notes else ""
        out.print(f"{path}: valid ({case.scene} scene '{case.name}')" + note)


# what `limit` prints: (meaning, unit) of each quantity of the fully developed state
LIMIT_QUANTITIES = {
    "I_star": ("inertial number (uniform across the layer)", "1"),
    "h_inf": ("layer thickness", "d"),
    "v_inf": ("depth-averaged velocity", "sqrt(g d)"),
    "u_surface": ("free-surface velocity", "sqrt(g d)"),
    "Q": ("mass flux per unit width", "rho_L d sqrt(g d)"),
    "Q_H": ("heavy grains' mass flux per unit width", "rho_L d sqrt(g d)"),
    "ycom_H_inf": ("centre of mass of the heavy grains", "d"),
    "ycom_L_inf": ("centre of mass of the light grains", "d"),
    "dycom_inf": ("Delta y_com = y_com,L - y_com,H", "d"),
    "f_base": ("heavy fraction at the base", "1"),
}


@app.command()
@guarded
def limit(case_file: CaseArg = None, out_dir: OutOpt = None, set_: SetOpt = None, force: ForceOpt = False) -> None:
    """Print and write the fully developed state the case tends to (runs/<name>/limit/)."""
    from .runs.dispatch import write_limit

    case = _load(case_file, set_)
    target, state = write_limit(case, _folder(out_dir, case, "limit", set_), force)
    out.print(f"fully developed state of '{case.name}' ({case.scene}; lengths in d, velocities in sqrt(g d)):")
    for k, v in state.summary().items():
        if isinstance(v, dict):  # the species, each with its own numbers
            for name, entry in v.items():
                numbers = ", ".join(f"{kk} = {vv:.10g}" for kk, vv in entry.items() if vv is not None)
                out.print(f"  {name:11s}: {numbers}")
        elif v is not None:
            meaning, unit = LIMIT_QUANTITIES.get(k, (k, ""))
            out.print(f"  {k:11s} = {v:<14.10g} {'' if unit == '1' else unit:18s} {meaning}")
    out.print(f"written to {target}/ (summary.json, profiles.csv)")


@app.command()
@guarded
def mesh(
    case_file: CaseArg = None,
    out_path: Annotated[Path | None, typer.Option(
        "--out", metavar="FILE.msh", show_default=False, help="the .msh file (default meshes/<name>.msh)")] = None,
    set_: SetOpt = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing mesh file")] = False,
) -> None:
    """Write the mesh a case is solved on as a gmsh file (run a case on it with numerics.mesh)."""
    from .runs.dispatch import write_case_mesh

    case = _load(case_file, set_)
    if out_path is None:
        variant = _variant(case, set_)
        out_path = Path("meshes") / (f"{case.name}__{variant}.msh" if variant else f"{case.name}.msh")
    target, grid = write_case_mesh(case, out_path, force)
    out.print(f"mesh {grid.label} (nx x nxi) of [0, {grid.length:g}] x [0, 1] written to {target}; "
              f"solve on it with --set numerics.mesh={target}")


@app.command()
@guarded
def run(
    case_file: CaseArg = None,
    out_dir: OutOpt = None,
    method: Annotated[str, typer.Option(
        metavar=METHOD_CHOICES, help="the solver: fem, marching (the cross-check) or baseline (the paper's "
                                     "Algorithm 1)")] = "fem",
    set_: SetOpt = None,
    force: ForceOpt = False,
) -> None:
    """Solve a case and write summary.json, profiles.csv and the fields (fields.vtu, fields.npz)."""
    from .runs.dispatch import check_method, run_case

    check_method(method)
    case = _load(case_file, set_)
    target = run_case(case, method, _folder(out_dir, case, method, set_), force, log=out.print)
    out.print(f"outputs written to {target}/")


@app.command()
@guarded
def compare(
    case_file: CaseArg = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", metavar="DIR", show_default=False, help="output folder (default runs/<name>/compare/)")] = None,
    set_: SetOpt = None,
    reuse: Annotated[bool, typer.Option(
        "--reuse", help="use finished runs of this very case (resume key) instead of solving: those in the "
                        "output folder, then those of 'chutefem run' (runs/<name>/fem, .../marching), read only")
    ] = False,
    force: ForceOpt = False,
    tol_rel: Annotated[float | None, typer.Option(
        "--tol-rel", metavar="R", show_default=False, help="max relative difference in h, v_avg")] = None,
    tol_abs: Annotated[float | None, typer.Option(
        "--tol-abs", metavar="A", show_default=False, help="max absolute difference in y_com, Delta y_com, u, f")
    ] = None,
) -> None:
    """Solve with FEM and marching and tabulate their differences (exit 1 beyond a given tolerance)."""
    from .runs.batch import Existing
    from .runs.compare import Tolerance, compare_case, table_lines

    case = _load(case_file, set_)
    target = _folder(out_dir, case, "compare", set_)
    sources = {m: _folder(None, case, m, set_) for m in ("fem", "marching")}
    report = compare_case(case, target, Existing(reuse, force), Tolerance(tol_rel, tol_abs), sources, log=out.print)
    for line in table_lines(report):
        out.print(line, markup=False)
    out.print(f"written to {target}/ (compare.json, compare.csv, compare.png)")
    if report["within_tolerance"] is False:
        _fail(f"differences exceed the given tolerance in {', '.join(report['failed'])} (marked FAIL above).", 1)


@app.command()
@guarded
def sweep(
    sweep_file: Annotated[Path, typer.Argument(metavar="SWEEP", help="sweep file (YAML: name, base, method, grid)")],
    out_dir: Annotated[Path | None, typer.Option(
        "--out", metavar="DIR", show_default=False, help="output folder (default runs/sweeps/<name>/)")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", metavar="N", min=1, help="parallel processes on this machine")
                    ] = 1,
    cold: Annotated[bool, typer.Option(
        "--cold", help="solve every point from the beginning (default: from its nearest solved neighbour's state)")
    ] = False,
    reuse: ReuseOpt = False,
    force: Annotated[bool, typer.Option(
        "--force", help="solve every point again (with --reuse: only those holding another case)")] = False,
) -> None:
    """Run a parameter sweep; under mpiexec the points spread over ranks. Exit 1 if a point failed."""
    from .runs.batch import Existing
    from .runs.sweep import run_sweep

    root = _is_root()
    target = run_sweep(sweep_file, out_dir, jobs, progress=_progress_bar("sweep") if root else None,
                       log=out.print if root else _silent, cold=cold, existing=Existing(reuse, force))
    if root:
        out.print(f"sweep results written to {target}/results.csv (one folder per point)")


@app.command()
@guarded
def study(
    case_file: CaseArg = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", metavar="DIR", show_default=False, help="output folder (default runs/<name>/study/)")] = None,
    levels: Annotated[int | None, typer.Option(
        "--levels", metavar="N", min=2, show_default=False, help="levels per series (default: fem 3, marching 4)")
    ] = None,
    methods: Annotated[str, typer.Option(
        "--methods", metavar="SERIES,...",
        help="comma list of series: fem, fem-p2, fem-supg, fem-galerkin, fem-logit, marching, marching-dx")
    ] = "fem,marching",
    reference: Annotated[str, typer.Option(
        "--reference", metavar="[marching|richardson|DIR]",
        help="marching (a finer marching solve), richardson, or a run folder")] = "marching",
    reference_nxi: Annotated[int | None, typer.Option(
        "--reference-nxi", metavar="N", min=2, show_default=False,
        help="nxi of the marching reference (default 4 x the finest marching level)")] = None,
    richardson_order: Annotated[float, typer.Option(
        "--richardson-order", metavar="P", help="order assumed by --reference richardson")] = 2.0,
    fem_coarse: Annotated[str | None, typer.Option(
        "--fem-coarse", metavar="NXxNXI", show_default=False,
        help="coarsest FEM mesh (default: the case's mesh / 2)")] = None,
    marching_coarse: Annotated[int | None, typer.Option(
        "--marching-coarse", metavar="N", min=2, show_default=False,
        help="coarsest marching nxi (default: the case's nxi)")] = None,
    marching_grading: Annotated[float | None, typer.Option(
        "--marching-grading", metavar="G", min=1.0, show_default=False,
        help="surface grading of marching runs (default: 30 for binary scenes on uniform case cells)")] = None,
    marching_dx0: Annotated[float | None, typer.Option(
        "--marching-dx0", metavar="DX", min=0.0, show_default=False,
        help="coarsest fixed step of the marching-dx series (default h0/10)")] = None,
    set_: SetOpt = None,
    reuse: ReuseOpt = False,
    force: Annotated[bool, typer.Option(
        "--force", help="solve every level again (with --reuse: only those holding another case)")] = False,
) -> None:
    """Convergence study: the case on a ladder of resolutions per method, error against wall time."""
    from .runs.study import StudySpec, markdown_table, orders_table, run_study

    spec = StudySpec.from_options(methods=methods, levels=levels, reference=reference, reference_nxi=reference_nxi,
                                  richardson_order=richardson_order, fem_coarse=fem_coarse,
                                  marching_coarse=marching_coarse, marching_grading=marching_grading,
                                  marching_dx0=marching_dx0)
    case = _load(case_file, set_)
    result = run_study(case, spec, _folder(out_dir, case, "study", set_), force, progress=_progress_bar("study"),
                       log=out.print, reuse=reuse)
    out.print("observed orders between successive levels:")
    for line in orders_table(result):
        out.print("  " + line, markup=False)
    out.print(markdown_table(result), markup=False)
    out.print(f"study written to {result.out}/ (study.csv, study.json, work_precision.png, error_vs_resolution.png)")
    if result.failed:
        _fail(f"{len(result.failed)} level(s) failed: {', '.join(result.failed)} "
              "(their logs are beside their folders); "
              "the table has the others. Rerun the same command with --reuse to retry them.", 1)


WrtOpt = Annotated[list[str] | None, typer.Option(
    "--wrt", metavar="KEY", show_default=False,
    help="a parameter to differentiate with respect to (repeatable): material.*, chute.theta_deg, "
    "inlet.height, inlet.velocity.mean, inlet.concentration.value, base.slip_velocity")]


@app.command()
@guarded
def sensitivity(
    case_file: CaseArg = None,
    wrt: WrtOpt = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", metavar="DIR", show_default=False, help="output folder (default runs/<name>/sensitivity/)")] = None,
    mode: Annotated[str, typer.Option(
        metavar="[auto|forward|adjoint]",
        help="auto (fewer linear solves), forward (one solve per parameter) or adjoint (one per output)")] = "auto",
    set_: SetOpt = None,
    force: ForceOpt = False,
) -> None:
    """Exact derivatives of h, v_avg, y_com at x = 0.1 L, 0.25 L, 0.5 L, L with respect to case parameters (FEM)."""
    from .runs.sensitivity import run_sensitivity

    case = _load(case_file, set_)
    root = _is_root()
    target, result = run_sensitivity(case, wrt or [], _folder(out_dir, case, "sensitivity", set_), force, mode,
                                     log=out.print if root else _silent)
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
        "--data", metavar="FILE.csv", show_default=False,
        help="CSV with the columns quantity,x,value[,sigma] (quantity: h, v_avg, ycom_H, ycom_L, dycom)",
    )] = None,
    fit: Annotated[list[str] | None, typer.Option(
        "--fit", metavar="KEY", show_default=False,
        help="a parameter to fit (repeatable), e.g. --fit material.a --fit material.c")] = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", metavar="DIR", show_default=False, help="output folder (default runs/<name>/calibration/)")] = None,
    max_evaluations: Annotated[int | None, typer.Option(
        "--max-evaluations", metavar="N", min=1, show_default=False,
        help="solves least_squares may ask for (default 100 per parameter)")] = None,
    set_: SetOpt = None,
    force: ForceOpt = False,
) -> None:
    """Fit case parameters to measured profiles: bounded least squares with the exact Jacobian (FEM)."""
    from .errors import InputError
    from .runs.calibration import run_calibration

    if data is None:
        raise InputError("calibrate needs --data FILE.csv (columns quantity,x,value and optionally sigma)")
    case = _load(case_file, set_)
    root = _is_root()
    target, result = run_calibration(case, data, fit or [], _folder(out_dir, case, "calibration", set_), force,
                                     log=out.print if root else _silent, comm=None, max_nfev=max_evaluations)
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


@app.command()
@guarded
def plot(
    runs: Annotated[list[Path], typer.Argument(metavar="RUN", help="run folders (of run, compare, sweep, study)")],
    out_path: Annotated[Path | None, typer.Option(
        "--out", metavar="FILE.png", show_default=False,
        help="the figure (default RUN/overview.png for one run; needed for several)")] = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing figure")] = False,
) -> None:
    """The overview figure: the heavy fraction f over the chute and h, v_avg, Delta y_com along it; several runs
    overlaid."""
    from .runs.overview import plot_runs

    target = plot_runs(runs, out_path, force)
    out.print(f"figure written to {target}")


def _silent(*args, **kwargs) -> None:
    """The log of ranks other than 0."""


def _is_root() -> bool:
    try:
        from mpi4py import MPI

        return MPI.COMM_WORLD.rank == 0
    except ImportError:  # pragma: no cover
        return True


def _progress_bar(label: str):
    """A rich progress bar over runs (already finished ones count as done), with the time elapsed and
    an estimate of the time left; the callback it yields takes (name, status), a "running" status does
    not advance."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    class _Bar:
        def __init__(self, total: int, done: int):
            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(), console=err)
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
