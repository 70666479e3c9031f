"""FEM vs marching: two discretisations of the same model, compared station by station.

``chutefem compare`` solves the case with both methods into its own folder,
``<out>/fem/`` and ``<out>/marching/`` (default out: runs/<name>/compare/), and never
into the folders of ``chutefem run``. With ``reuse`` it takes, instead of solving, a
finished run of this very case (its resume key, runs/folder.resume_key) from its own
folder or, read only, from the folder ``chutefem run`` writes for the case
(``sources``). Into an existing folder it needs ``reuse`` or ``force`` (runs/batch.check_reuse);
a run there holding another case is replaced only with ``force``. Each run is written whole
or not at all (runs/folder.py), so a compare stopped half-way resumes with ``reuse``.

Both runs are read back as Solutions (runs/folder.py). The table (difference.py, also every
coupled FEM run's cross-check): at the stations x = 0.1 L, 0.25 L, 0.5 L and L, the max
relative difference in h and v_avg and the max absolute difference in y_com,H, y_com,L,
Delta y_com and in the u and f fields; ``tol_rel`` / ``tol_abs`` gate it row by row
(a row without a tolerance is reported, not gated; ``within_tolerance`` is None when no
tolerance is given at all). The same profile differences maximised over the whole chute
(every FEM column) are reported beside it, for information: they include the inlet layer,
where both methods are least resolved. Written: compare.json, compare.csv (one row per
quantity: kind, difference, tolerance, status) and compare.png (the two solutions overlaid).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from ..schema import Case
from ..solution import Solution
from .batch import Existing, Job, check_reuse, state
from .difference import RELATIVE, STATIONS, differences
from .dispatch import run_case
from .folder import atomic_file, check_target, read_run, write_json, write_text

METHODS = ("fem", "marching")


class Tolerance(NamedTuple):
    """compare's gates: the largest relative difference in h and v_avg, the largest absolute one
    in the centres of mass and the fields (None: not gated)."""

    relative: float | None = None
    absolute: float | None = None


def compare_case(case: Case, out: Path, existing: Existing, tolerance: Tolerance,
                 sources: dict[str, Path] | None = None, log=print) -> dict:
    """Solve (or reuse) both methods' runs of ``case`` under ``out``, tabulate and plot their
    differences there; returns the report (``within_tolerance``: True, False, or None when no
    tolerance is given)."""
    out = Path(out)
    jobs = [Job(m, case, m, out / m) for m in METHODS]
    check_reuse(jobs, out, existing, "compare", "run")
    reuse, force = existing.reuse, existing.force
    check_target(out, True)  # writable, before any solve
    runs, folders = {}, {}
    for job in jobs:
        # each run is written whole or not at all (run_case): a compare that fails half-way keeps
        # the finished run for --reuse, and a failed solve its state in <out>/<method>.FAILED
        folders[job.method] = _finished(job, sources or {}) if reuse else None
        if folders[job.method] is None:
            folders[job.method] = run_case(case, job.method, job.folder, force=force, log=log)
        else:
            log(f"reusing {folders[job.method]}/ (it holds this very case)")
        runs[job.method] = read_run(folders[job.method])
    report = _report(case, runs["fem"], runs["marching"], tolerance, folders)
    out.mkdir(parents=True, exist_ok=True)  # both runs may be reused from elsewhere
    _write(out, report, runs, case)
    return report


def _finished(job: Job, sources: dict[str, Path]) -> Path | None:
    """The folder of a finished run of ``job``'s case and method: its own, else the ``sources`` one."""
    for folder in (job.folder, sources.get(job.method)):
        if folder is not None and state(Job(job.name, job.case, job.method, Path(folder)))[0] == "finished":
            return Path(folder)
    return None


def _report(case: Case, fem: Solution, march: Solution, tolerance: Tolerance, folders: dict) -> dict:
    tol_rel, tol_abs = tolerance
    table, whole = differences(fem, march, case.chute.length)
    rows = []
    for k, v in table.items():
        relative = k in RELATIVE
        tol = tol_rel if relative else tol_abs
        rows.append({"quantity": k, "kind": "max relative" if relative else "max absolute", "difference": v,
                     "tolerance": tol, "within": None if tol is None else v <= tol})
    gated = [r for r in rows if r["within"] is not None]
    failed = [r["quantity"] for r in gated if not r["within"]]
    return {"case": case.name, "rows": rows, "differences": table, "differences_whole_chute": whole,
            "tolerances": {"relative (h, v_avg)": tol_rel, "absolute (ycom, dycom, fields)": tol_abs},
            "within_tolerance": (not failed) if gated else None, "failed": failed,
            "runs": {m: str(f) for m, f in folders.items()},
            "resolution": {s.method: s.summary.get("mesh") for s in (fem, march)},
            "wall_time_s": {s.method: s.summary.get("wall_time_s") for s in (fem, march)}}


def _write(folder: Path, report: dict, runs: dict[str, Solution], case: Case) -> None:
    write_json(folder / "compare.json", report)
    lines = ["quantity,kind,difference,tolerance,status"]
    for r in report["rows"]:
        status = "not gated" if r["within"] is None else ("ok" if r["within"] else "FAIL")
        tol = "" if r["tolerance"] is None else repr(float(r["tolerance"]))
        lines.append(f"{r['quantity']},{r['kind']},{r['difference']!r},{tol},{status}")
    for k, v in report["differences_whole_chute"].items():
        kind = "max relative" if k.removesuffix("_all_x") in RELATIVE else "max absolute"
        lines.append(f"{k},{kind} over the whole chute,{v!r},,information")
    write_text(folder / "compare.csv", "\n".join(lines) + "\n")
    plot_comparison(folder / "compare.png", runs["fem"], runs["marching"], case)


def resolution_text(method: str, mesh: dict | None) -> str:
    """A run's resolution in words (summary.json's ``mesh``)."""
    m = mesh or {}
    if method == "fem":
        return (f"{m.get('nx')} x {m.get('nxi')} cells, degree {m.get('degree')}, surface grading "
                f"{float(m.get('surface_grading', 1.0)):.3g}, inlet grading {float(m.get('inlet_grading', 1.0)):.3g}")
    return (f"{m.get('nxi')} cells across the layer, surface grading {float(m.get('surface_grading', 1.0)):.3g}, "
            f"{m.get('steps')} steps ({m.get('step_control', 'steps')})")


def table_lines(report: dict) -> list[str]:
    """The report as text: what was compared, the table with failing rows marked, the verdict."""
    lines = [f"{m:8s} {resolution_text(m, report['resolution'].get(m))}  [{report['runs'][m]}]" for m in METHODS]
    lines.append(f"differences at x = {', '.join('L' if s == 1 else f'{s:g} L' for s in STATIONS)}:")
    lines.append(f"  {'quantity':10s} {'measure':13s} {'difference':>11s} {'tolerance':>10s}  status")
    for r in report["rows"]:
        tol = "-" if r["tolerance"] is None else f"{r['tolerance']:.3g}"
        status = "" if r["within"] is None else ("ok" if r["within"] else "FAIL  <--")
        lines.append(f"  {r['quantity']:10s} {r['kind']:13s} {r['difference']:11.3e} {tol:>10s}  {status}")
    lines.append("over the whole chute (every FEM column; information, not gated):")
    for k, v in report["differences_whole_chute"].items():
        name = k.removesuffix("_all_x")
        lines.append(f"  {name:10s} {'max relative' if name in RELATIVE else 'max absolute':13s} {v:11.3e}")
    if report["within_tolerance"] is None:
        lines.append("no tolerance given (--tol-rel for h and v_avg, --tol-abs for the rest): the differences are "
                     "reported, nothing is checked")
    elif report["within_tolerance"]:
        lines.append("every gated difference is within its tolerance")
    return lines


def plot_comparison(path: Path, fem: Solution, march: Solution, case: Case) -> None:
    """compare.png: h, v_avg and Delta y_com along the chute, and u (f) across the layer at the
    stations, FEM solid against marching dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fields = [n for n in ("u", "f") if n in fem.fields and n in march.fields]
    along = [k for k in ("h", "v_avg", "dycom") if fem.profile(k) is not None and march.profile(k) is not None]
    ncol = max(len(along), len(fields))
    fig, axes = plt.subplots(2, ncol, figsize=(4.2 * ncol, 6.4), squeeze=False)
    labels = {"h": "h / d", "v_avg": r"$v_{avg} / \sqrt{gd}$", "dycom": r"$\Delta y_{com} / d$"}
    for ax, k in zip(axes[0], along):
        ax.plot(fem.profiles.x, fem.profile(k), "C0-", label="FEM")
        ax.plot(march.profiles.x, march.profile(k), "C3--", label="marching")
        ax.set_xlabel("x / d")
        ax.set_ylabel(labels[k])
    for ax, name in zip(axes[1], fields):
        for i, s in enumerate(STATIONS):
            x = s * case.chute.length
            ax.plot(fem.field_at(name, x, fem.xi), fem.xi, f"C{i}-", label=f"x = {s:g} L")
            ax.plot(march.field_at(name, x, march.xi), march.xi, f"C{i}--")
        ax.set_xlabel(r"$u / \sqrt{gd}$" if name == "u" else "f (heavy fraction)")
        ax.set_ylabel(r"$\xi = y / h$")
    for ax in list(axes[0][len(along):]) + list(axes[1][len(fields):]):
        ax.axis("off")
    axes[0][0].legend(fontsize=8)
    if fields:
        axes[1][0].legend(fontsize=7, title="FEM solid, marching dashed", title_fontsize=7)
    fig.suptitle(f"{case.name}: FEM against marching", fontsize=10)
    fig.tight_layout()
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
