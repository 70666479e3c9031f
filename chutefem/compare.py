"""FEM vs marching: two discretisations of the same model, compared station by station.

Both methods write ``profiles.csv`` (x, h, v_avg, ycom_H, ycom_L, dycom) and
``fields.npz`` (x, xi, h, u, f on their own grids). The table is the issue's: at
the stations x = 0.1 L, 0.25 L, 0.5 L and L (profiles interpolated linearly in x;
the u and f fields of both interpolated in xi to a common fine grid inside both
grids), the max relative difference in h and v_avg and the max absolute
difference in y_com,H, y_com,L, Delta y_com and in the fields; ``--tol-rel`` /
``--tol-abs`` apply to it. The same profile differences maximised over the whole
chute (every FEM column, the marching interpolated to it) are reported beside
it (``*_all_x``), for information: they include the inlet layer (the first few d),
where both methods are least resolved.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .config import Case
from .errors import InputError
from .output import atomic_run_dir, default_run_dir, write_json

STATIONS = (0.1, 0.25, 0.5, 1.0)
RELATIVE = ("h", "v_avg")
ABSOLUTE = ("ycom_H", "ycom_L", "dycom")


def read_profiles(folder: Path) -> dict[str, np.ndarray]:
    path = Path(folder) / "profiles.csv"
    if not path.is_file():
        raise InputError(f"{path} not found: run the case first (or drop --reuse)")
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in rows[0]:
        vals = [r[k] for r in rows]
        out[k] = None if all(v == "" for v in vals) else np.array([float(v) for v in vals])
    return out


def _field_at(fields, name: str, x: float, xi: np.ndarray):
    """Field ``name`` at station x, interpolated linearly in x between columns and in xi."""
    X, XI, A = fields["x"], fields["xi"], fields[name]
    j = int(np.clip(np.searchsorted(X, x) - 1, 0, len(X) - 2))
    t = (x - X[j]) / (X[j + 1] - X[j])
    col = (1 - t) * A[j] + t * A[j + 1]
    return np.interp(xi, XI, col)


def _profile_difference(k: str, xs, pf, pm) -> float:
    mine, other = np.interp(xs, pf["x"], pf[k]), np.interp(xs, pm["x"], pm[k])
    d = np.abs(mine - other)
    return float(np.max(d / np.abs(other))) if k in RELATIVE else float(np.max(d))


def differences(fem_dir: Path, march_dir: Path, length: float) -> tuple[dict, dict]:
    """(the table at the stations, the profile differences over the whole chute)."""
    pf, pm = read_profiles(fem_dir), read_profiles(march_dir)
    stations = np.array(STATIONS) * length
    table, whole = {}, {}
    for k in RELATIVE + ABSOLUTE:
        if pf.get(k) is None or pm.get(k) is None:
            continue
        table[k] = _profile_difference(k, stations, pf, pm)
        whole[f"{k}_all_x"] = _profile_difference(k, pf["x"], pf, pm)
    ff, fm = np.load(Path(fem_dir) / "fields.npz"), np.load(Path(march_dir) / "fields.npz")
    # only where both grids have data: the marching values sit at cell centres,
    # so the end half-cells would be extrapolation, not comparison
    xi = np.linspace(max(ff["xi"][0], fm["xi"][0]), min(ff["xi"][-1], fm["xi"][-1]), 401)
    for name in ("u", "f"):
        if name not in ff or name not in fm:
            continue
        for s in STATIONS:
            d = np.abs(_field_at(ff, name, s * length, xi) - _field_at(fm, name, s * length, xi))
            table[f"{name}@{s:g}L"] = float(np.max(d))
    return table, whole


def compare_case(case: Case, reuse: bool, tol_rel: float | None, tol_abs: float | None,
                 force: bool, log=print) -> tuple[dict, bool]:
    from .workflows import run_case

    dirs = {m: default_run_dir(case.name, m) for m in ("fem", "marching")}
    for method, d in dirs.items():
        if not (reuse and (d / "summary.json").is_file()):
            run_case(case, method, d, force=True, log=log)
    summaries = {m: json.loads((d / "summary.json").read_text()) for m, d in dirs.items()}
    table, whole = differences(dirs["fem"], dirs["marching"], case.chute.length)
    ok = True
    for k, v in table.items():
        tol = tol_rel if k in RELATIVE else tol_abs
        if tol is not None and v > tol:
            ok = False
    report = {"case": case.name, "differences": table, "differences_whole_chute": whole,
              "tolerances": {"relative (h, v_avg)": tol_rel, "absolute (ycom, dycom, fields)": tol_abs},
              "within_tolerance": ok,
              "resolution": {m: s.get("mesh") for m, s in summaries.items()},
              "wall_time_s": {m: s.get("wall_time_s") for m, s in summaries.items()}}
    target = default_run_dir(case.name, "compare")
    with atomic_run_dir(target, force=True) as tmp:
        write_json(tmp / "compare.json", report)
        with open(tmp / "compare.csv", "w") as fh:
            fh.write("quantity,kind,difference\n")
            for k, v in table.items():
                fh.write(f"{k},{'max relative' if k in RELATIVE else 'max absolute'},{v!r}\n")
            for k, v in whole.items():
                kind = "max relative" if k.removesuffix("_all_x") in RELATIVE else "max absolute"
                fh.write(f"{k},{kind} over the whole chute (information),{v!r}\n")
    return report, ok
