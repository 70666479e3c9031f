"""FEM vs marching: two discretisations of the same model, compared station by station.

Both run folders are read back as Solutions (runs/folder.py): the profiles (x, h,
v_avg, ycom_H, ycom_L, dycom) and the nodal fields (u, f on their own grids). The
table (difference.py, also every coupled FEM run's cross-check) is the issue's: at the
stations x = 0.1 L, 0.25 L, 0.5 L and L (profiles interpolated linearly in x; the u and
f fields of both interpolated in xi to a common fine grid inside both grids), the max
relative difference in h and v_avg and the max absolute difference in y_com,H, y_com,L,
Delta y_com and in the fields; ``--tol-rel`` / ``--tol-abs`` apply to it. The same
profile differences maximised over the whole
chute (every FEM column, the marching interpolated to it) are reported beside it
(``*_all_x``), for information: they include the inlet layer (the first few d),
where both methods are least resolved.
"""

from __future__ import annotations

from ..schema import Case
from .batch import Job, state
from .difference import RELATIVE, differences
from .dispatch import run_case
from .folder import atomic_run_dir, default_run_dir, read_run, write_json, write_text


def compare_case(case: Case, reuse: bool, tol_rel: float | None, tol_abs: float | None,
                 log=print) -> tuple[dict, bool]:
    """Solve (or, with ``reuse``, read the finished runs of this very case) with both methods,
    tabulate the differences into runs/<name>/compare/; returns (report, within tolerance)."""
    jobs = [Job(m, case, m, default_run_dir(case.name, m)) for m in ("fem", "marching")]
    for job in jobs:
        status, change = state(job)
        if reuse and status == "finished":
            continue
        if reuse and change:
            log(f"runs/{case.name}/{job.method} holds another case ({change}): solving again")
        run_case(case, job.method, job.folder, force=True, log=log)
    fem, march = (read_run(job.folder) for job in jobs)
    table, whole = differences(fem, march, case.chute.length)
    ok = all(v <= tol for k, v in table.items()
             if (tol := (tol_rel if k in RELATIVE else tol_abs)) is not None)
    report = {"case": case.name, "differences": table, "differences_whole_chute": whole,
              "tolerances": {"relative (h, v_avg)": tol_rel, "absolute (ycom, dycom, fields)": tol_abs},
              "within_tolerance": ok,
              "resolution": {s.method: s.summary.get("mesh") for s in (fem, march)},
              "wall_time_s": {s.method: s.summary.get("wall_time_s") for s in (fem, march)}}
    with atomic_run_dir(default_run_dir(case.name, "compare"), force=True) as tmp:
        write_json(tmp / "compare.json", report)
        lines = ["quantity,kind,difference"]
        lines += [f"{k},{'max relative' if k in RELATIVE else 'max absolute'},{v!r}" for k, v in table.items()]
        for k, v in whole.items():
            kind = "max relative" if k.removesuffix("_all_x") in RELATIVE else "max absolute"
            lines.append(f"{k},{kind} over the whole chute (information),{v!r}")
        write_text(tmp / "compare.csv", "\n".join(lines) + "\n")
    return report, ok
