"""Convergence studies: a case on a ladder of resolutions per method, error against run time.

``chutefem study CASE.yaml`` solves the case on a ladder of resolutions for
each requested series and tabulates, per level, its cost (unknowns, Newton
iterations, wall time, peak memory) and its error in every published quantity
against one stated reference:

========== ==============================================================
series     ladder (level k = 0, 1, ...; doubling)
========== ==============================================================
fem        nx x nxi = (nx, nxi) * 2^(k-1) of the case (125x12, 250x25,
           500x50 for the default case) or ``--fem-coarse`` * 2^k;
           the case's degree, SUPG and grading
fem-p2     degree 2 on the fem ladder halved in each direction (the same
           unknowns as fem, level by level)
fem-supg   the fem ladder with SUPG on
fem-galerkin  the fem ladder with SUPG off
fem-logit  the fem ladder with the logit Galerkin species scheme
           (``species_scheme: galerkin``) instead of the box scheme
marching   nxi = nxi_0 2^k (nxi_0 = the case's nxi or ``--marching-coarse``),
           adaptive steps with rtol = rtol_case / 4^k (the x error falls as
           the xi error does, both second order)
marching-dx  the same nxi, fixed steps dx = dx_0 / 2^k (dx_0 = h0 / 10 or
           ``--marching-dx0``; it must resolve the inlet layer)
========== ==============================================================

Binary marching series (and the marching reference) use cells graded toward the
free surface (``surface_grading`` 30 when the case has uniform cells: the
README's condition for second order in nxi); ``--marching-grading`` overrides.

References (``--reference``):

- ``marching`` (default): one finer marching solve, nxi = 4 x the finest
  marching level (800 for the default ladder), rtol = the finest level's / 16,
  graded; the marching method is second order in nxi and x and cheap, so its
  own error is ~1/16 of the finest level's.
- ``richardson``: per series, the extrapolation q_f + (q_f - q_c)/(2^p - 1) of
  its two finest levels (p = ``--richardson-order``, default 2, assumed, not
  measured), evaluated at the series' coarsest columns. By construction the
  last observed order then equals p: it is a consistency check only.
- a run folder (``summary.json``, ``profiles.csv``, ``fields.npz``), e.g. an
  earlier fine FEM run.

Errors (compare.py conventions): h(x) and v_avg(x) max relative over the
level's own columns (the reference interpolated there), y_com,H, y_com,L,
Delta y_com max absolute; L_flow, L_seg absolute difference (when both are
not null); the u and f fields max absolute over xi at x = 0.1 L, 0.25 L,
0.5 L and L (``compare._field_at``; ``u``/``f`` is the max over the stations),
and ``u_L1``/``f_L1``, their mean absolute error over xi (max over the
stations): the max-norm of f does not converge under refinement where the
free-surface layer f ~ (1 - xi)^A is unresolved, its xi-mean does.
Observed order between levels k-1 and k: log(e_{k-1}/e_k) / log(n_k/n_{k-1}),
n = sqrt(nx nxi) degree (FEM) or nxi (marching).

Every level is an ordinary run, ``<out>/<series>/<label>/``, solved in its
own process (``chutefem run``), so that its wall time and peak memory (the
child's peak resident set, ``os.wait4``) are its own. Run folders are atomic
(output.py): a killed study restarted with the same command reuses the
finished levels whose ``summary.json`` holds the same case, and redoes the
rest. Outputs: ``study.csv``, ``study.json``, ``work_precision.png`` (error vs
wall time, log-log, one panel per quantity, one line per series) and
``error_vs_resolution.png``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from .compare import STATIONS, _field_at, read_profiles
from .config import Case, load_case
from .errors import InputError, SolverError
from .output import SUMMARY, default_run_dir, write_json
from .sweep import null_progress as _null_progress

SERIES = ("fem", "fem-p2", "fem-supg", "fem-galerkin", "fem-logit", "marching", "marching-dx")
DEFAULT_SERIES = ("fem", "marching")
DEFAULT_LEVELS = {"fem": 3, "fem-p2": 3, "fem-supg": 3, "fem-galerkin": 3, "fem-logit": 3, "marching": 4,
                  "marching-dx": 4}
RELATIVE = ("h", "v_avg")
ABSOLUTE = ("ycom_H", "ycom_L", "dycom")
LENGTHS = ("L_flow", "L_seg")
FIELDS = ("u", "f")
GRADED = 30.0  # surface grading of binary marching runs with uniform case cells
REF_FACTOR = 4  # reference nxi / finest marching nxi


@dataclass
class Level:
    series: str
    method: str  # fem | marching (what `chutefem run --method` gets)
    label: str
    overrides: dict  # numerics key -> value
    n: float  # a linear resolution, for observed orders
    case: Case | None = None
    folder: Path | None = None

    @property
    def name(self) -> str:
        return f"{self.series}/{self.label}"


def _fem_base(case: Case, coarse: tuple[int, int] | None):
    if coarse is not None:
        return coarse, 0
    return (case.numerics.nx, case.numerics.nxi), -1


def _scaled(v: int, e: int) -> int:
    return max(2, int(math.floor(v * 2.0 ** e + 1e-9)))


def _marching_grading(case: Case, grading: float | None) -> float:
    if grading is not None:
        return grading
    g = case.numerics.surface_grading
    return GRADED if case.binary and g == 1.0 else g


def build_ladder(case: Case, series: list[str], levels: int | None = None,
                 fem_coarse: tuple[int, int] | None = None, marching_coarse: int | None = None,
                 marching_grading: float | None = None, marching_dx0: float | None = None) -> list[Level]:
    """The levels of every series, coarse to fine (not yet bound to a folder)."""
    num = case.numerics
    out: list[Level] = []
    for s in series:
        if s not in SERIES:
            raise InputError(f"--methods: unknown series {s!r}; use a comma list of {', '.join(SERIES)}")
        nlev = levels if levels is not None else DEFAULT_LEVELS[s]
        if s.startswith("fem"):
            (nx0, nxi0), e0 = _fem_base(case, fem_coarse)
            degree = 2 if s == "fem-p2" else num.degree
            shift = -1 if s == "fem-p2" else 0  # same unknowns as the degree-1 ladder
            supg = {"fem-supg": True, "fem-galerkin": False}.get(s, num.supg)
            scheme = {"fem-logit": "galerkin", "fem-p2": "auto"}.get(s, num.species_scheme)
            for k in range(nlev):
                nx, nxi = _scaled(nx0, e0 + k + shift), _scaled(nxi0, e0 + k + shift)
                out.append(Level(s, "fem", f"{nx}x{nxi}",
                                 {"nx": nx, "nxi": nxi, "degree": degree, "supg": supg, "species_scheme": scheme},
                                 math.sqrt(nx * nxi) * degree))
        else:
            n0 = marching_coarse if marching_coarse is not None else num.nxi
            g = _marching_grading(case, marching_grading)
            # fixed steps must resolve the inlet layer (a few h0 long) from the first level:
            # dx_0 = h0/10 unless given (not L-based: BDF2 on an unresolved stiff inlet layer
            # shows order ~1 in max over x)
            dx0 = marching_dx0 if marching_dx0 is not None else case.inlet.height / 10
            for k in range(nlev):
                n = n0 * 2 ** k
                if s == "marching":
                    ov = {"nxi": n, "surface_grading": g, "rtol": num.rtol / 4 ** k, "dx": None}
                    label = f"nxi{n}"
                else:
                    ov = {"nxi": n, "surface_grading": g, "dx": dx0 / 2 ** k}
                    label = f"nxi{n}-dx{dx0 / 2 ** k:g}"
                out.append(Level(s, "marching", label, ov, float(n)))
    return out


def reference_level(case: Case, ladder: list[Level], nxi: int | None = None,
                    marching_grading: float | None = None) -> Level:
    """The default reference: a marching solve finer than every marching level."""
    march = [lv for lv in ladder if lv.method == "marching"]
    if march:
        finest_n = max(lv.overrides["nxi"] for lv in march)
        rtol = min(lv.overrides.get("rtol") or case.numerics.rtol for lv in march)
    else:  # FEM-only study: as if the default marching ladder had run
        finest_n = case.numerics.nxi * 2 ** (DEFAULT_LEVELS["marching"] - 1)
        rtol = case.numerics.rtol / 4 ** (DEFAULT_LEVELS["marching"] - 1)
    n = nxi if nxi is not None else REF_FACTOR * finest_n
    ov = {"nxi": n, "surface_grading": _marching_grading(case, marching_grading), "rtol": rtol / 16, "dx": None}
    return Level("reference", "marching", f"marching-nxi{n}", ov, float(n))


def _bind(lv: Level, base: dict, overrides: list[str], source: str, root: Path) -> Level:
    from .config import apply_overrides, case_from_dict

    data = apply_overrides(base, overrides)
    num = dict(data.get("numerics") or {})
    for k, v in lv.overrides.items():
        if v is None:
            num.pop(k, None)
        else:
            num[k] = v
    data["numerics"] = num
    lv.case = case_from_dict(data, f"{source} (study level {lv.name})", None)
    lv.folder = root / lv.series / lv.label
    return lv


# -- running -----------------------------------------------------------------

def _finished(lv: Level) -> bool:
    p = lv.folder / SUMMARY
    if not p.is_file():
        return False
    try:
        s = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    return s.get("case") == lv.case.model_dump(mode="json") and s.get("method") == lv.method


def _process_file(lv: Level) -> Path:
    return lv.folder.parent / f"{lv.folder.name}.process.json"


def run_level(lv: Level, force: bool = False) -> dict:
    """Solve one level in a child ``chutefem run``; returns its process record."""
    lv.folder.parent.mkdir(parents=True, exist_ok=True)
    case_file = lv.folder.parent / f"{lv.folder.name}.case.yaml"
    case_file.write_text(yaml.safe_dump(lv.case.model_dump(mode="json"), sort_keys=False))
    log_file = lv.folder.parent / f"{lv.folder.name}.log"
    cmd = [sys.executable, "-m", "chutefem.cli", "run", str(case_file), "--method", lv.method,
           "--out", str(lv.folder)]
    if force or lv.folder.exists():  # a stale level (another case) is replaced
        cmd.append("--force")
    env = dict(os.environ)
    env.pop("CHUTEFEM_DEBUG", None)
    t0 = time.perf_counter()
    with open(log_file, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:  # Ctrl-C: the child got SIGINT too; let it remove its partial folder
            try:
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=20)
            except (subprocess.TimeoutExpired, OSError):
                proc.kill()
                proc.wait()
            raise
        proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if proc.returncode == 130:
        raise KeyboardInterrupt
    rec = {"command": cmd, "exit_code": proc.returncode, "process_wall_s": wall,
           "process_peak_memory_mb": usage.ru_maxrss / 1024.0, "log": str(log_file)}
    if proc.returncode != 0 or not (lv.folder / SUMMARY).is_file():
        tail = [ln for ln in log_file.read_text().splitlines() if ln.strip()][-3:]
        rec["error"] = " ".join(tail) or f"exit code {proc.returncode}"
        return rec
    write_json(_process_file(lv), rec)
    return rec


# -- reading and errors ----------------------------------------------------------

@dataclass
class RunData:
    folder: Path
    summary: dict
    profiles: dict
    fields: dict

    @classmethod
    def load(cls, folder: Path) -> "RunData":
        folder = Path(folder)
        for f in (SUMMARY, "profiles.csv", "fields.npz"):
            if not (folder / f).is_file():
                raise InputError(f"reference/level folder {folder} has no {f}: it is not a finished run")
        with np.load(folder / "fields.npz") as z:
            fields = {k: np.asarray(z[k]) for k in z.files}
        return cls(folder, json.loads((folder / SUMMARY).read_text()), read_profiles(folder), fields)

    def profile(self, key, x):
        p = self.profiles.get(key)
        return None if p is None else np.interp(x, self.profiles["x"], p)

    def field(self, name, xs, xi):
        return None if name not in self.fields else _field_at(self.fields, name, xs, xi)

    def scalar(self, key):
        v = self.summary.get(key)
        return None if v is None else float(v)

    def xi_range(self):
        xi = self.fields["xi"]
        return float(xi[0]), float(xi[-1])


@dataclass
class Richardson:
    """q_f + (q_f - q_c)/(2^p - 1) from the two finest levels of one series."""

    fine: RunData
    coarse: RunData
    p: float
    ratio: float = 2.0

    @property
    def _w(self):
        return 1.0 / (self.ratio ** self.p - 1.0)

    def _mix(self, a, b):
        return None if a is None or b is None else a + (a - b) * self._w

    def profile(self, key, x):
        return self._mix(self.fine.profile(key, x), self.coarse.profile(key, x))

    def field(self, name, xs, xi):
        return self._mix(self.fine.field(name, xs, xi), self.coarse.field(name, xs, xi))

    def scalar(self, key):
        return self._mix(self.fine.scalar(key), self.coarse.scalar(key))

    def xi_range(self):
        (a0, a1), (b0, b1) = self.fine.xi_range(), self.coarse.xi_range()
        return max(a0, b0), min(a1, b1)


def error_keys(scene: str) -> list[str]:
    keys = list(RELATIVE)
    if scene != "flow":
        keys += list(ABSOLUTE)
    keys += ["L_flow"] if scene != "segregation" else []
    keys += ["L_seg"] if scene != "flow" else []
    keys += ["u", "u_L1"] + [f"u@{s:g}L" for s in STATIONS]
    if scene != "flow":
        keys += ["f", "f_L1"] + [f"f@{s:g}L" for s in STATIONS]
    return keys


def errors(run: RunData, ref, length: float, x: np.ndarray | None = None, xi_range=None) -> dict:
    """Errors of ``run`` against ``ref`` at columns ``x`` (default: the run's own)."""
    x = run.profiles["x"] if x is None else x
    out: dict[str, float | None] = {}
    for k in RELATIVE + ABSOLUTE:
        a, b = run.profile(k, x), ref.profile(k, x)
        if a is None or b is None:
            continue
        d = np.abs(a - b)
        out[k] = float(np.max(d / np.abs(b))) if k in RELATIVE else float(np.max(d))
    for k in LENGTHS:
        a, b = run.scalar(k), ref.scalar(k)
        out[k] = None if a is None or b is None else abs(a - b)
    lo, hi = ref.xi_range()
    r0, r1 = run.xi_range() if xi_range is None else xi_range
    xi = np.linspace(max(lo, r0), min(hi, r1), 401)
    for name in FIELDS:
        per, l1 = [], []
        for s in STATIONS:
            a, b = run.field(name, s * length, xi), ref.field(name, s * length, xi)
            if a is None or b is None:
                continue
            out[f"{name}@{s:g}L"] = float(np.max(np.abs(a - b)))
            per.append(out[f"{name}@{s:g}L"])
            l1.append(float(np.mean(np.abs(a - b))))  # uniform xi points: the xi-mean
        if per:
            out[name] = max(per)
            out[f"{name}_L1"] = max(l1)
    return out


def observed_order(e0, e1, n0, n1):
    if e0 is None or e1 is None or e0 <= 0 or e1 <= 0 or n1 == n0:
        return None
    return math.log(e0 / e1) / math.log(n1 / n0)


# -- the study -------------------------------------------------------------------

@dataclass
class StudyResult:
    out: Path
    rows: list[dict]
    orders: dict  # series -> quantity -> list of orders
    reference: str
    failed: list[str] = field(default_factory=list)


def parse_resolution(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        a, b = text.lower().split("x")
        return int(a), int(b)
    except ValueError:
        raise InputError(f"--fem-coarse {text!r}: expected NXxNXI, e.g. 125x12") from None


def run_study(case_path: Path | None, overrides: list[str] | None = None, out_dir: Path | None = None,
              methods: str = ",".join(DEFAULT_SERIES), levels: int | None = None,
              reference: str = "marching", reference_nxi: int | None = None,
              richardson_order: float = 2.0, fem_coarse: str | None = None,
              marching_coarse: int | None = None, marching_grading: float | None = None,
              marching_dx0: float | None = None, force: bool = False, progress=None, log: Callable = print) -> StudyResult:
    overrides = list(overrides or [])
    case = load_case(case_path, overrides)
    case.check_flowing_window()
    if levels is not None and levels < 2:
        raise InputError(f"--levels {levels}: a study needs at least 2 levels per series")
    series = [s.strip() for s in methods.split(",") if s.strip()]
    if not series:
        raise InputError("--methods is empty; give e.g. fem,marching")
    root = Path(out_dir) if out_dir is not None else default_run_dir(case.name, "study")
    source = "<built-in default>" if case_path is None else str(case_path)
    # every level starts from the validated case (overrides applied, table paths resolved)
    base = json.loads(json.dumps(case.model_dump(mode="json")))
    overrides = []
    ladder = build_ladder(case, series, levels, parse_resolution(fem_coarse), marching_coarse, marching_grading,
                          marching_dx0)
    for lv in ladder:
        _bind(lv, base, overrides, source, root)

    ref_kind = reference
    ref_level = None
    if reference == "marching":
        ref_level = _bind(reference_level(case, ladder, reference_nxi, marching_grading), base, overrides,
                          source, root)
        ref_text = (f"marching nxi {ref_level.overrides['nxi']}, surface_grading "
                    f"{ref_level.overrides['surface_grading']:g}, rtol {ref_level.overrides['rtol']:.3g} "
                    f"({ref_level.folder}); the marching method is second order and cheap")
    elif reference == "richardson":
        ref_text = (f"Richardson extrapolation of each series' two finest levels, assumed order "
                    f"{richardson_order:g}, at the series' coarsest columns")
    else:
        ref_path = Path(reference)
        RunData.load(ref_path)  # fail before any solve
        ref_kind = "run"
        ref_text = f"the run in {ref_path}"

    todo = ([ref_level] if ref_level is not None else []) + ladder
    root.mkdir(parents=True, exist_ok=True)
    process: dict[str, dict] = {}
    failed: list[str] = []
    done0 = sum(1 for lv in todo if not force and _finished(lv))
    log(f"study of '{case.name}' ({case.scene}): {len(ladder)} levels in {', '.join(series)}; "
        f"{done0} of {len(todo)} runs already finished in {root}/")
    log(f"reference: {ref_text}")
    with (progress or _null_progress)(len(todo), done0) as report:
        for lv in todo:
            if not force and _finished(lv):
                continue
            report(lv.name, "running")
            rec = run_level(lv, force)
            if "error" in rec:
                failed.append(lv.name)
                process[lv.name] = rec
                report(lv.name, "failed")
                log(f"  {lv.name} failed: {rec['error']} (log: {rec['log']})")
                if lv is ref_level:
                    raise SolverError(f"the reference run {lv.name} failed: {rec['error']} (log: {rec['log']})")
            else:
                report(lv.name, f"{rec['process_wall_s']:.1f} s")

    # -- errors
    length = case.chute.length
    keys = error_keys(case.scene)
    rows: list[dict] = []
    data: dict[str, RunData | None] = {}
    for lv in ladder:
        data[lv.name] = RunData.load(lv.folder) if lv.name not in failed and _finished(lv) else None
    refs: dict[str, object] = {}
    evalx: dict[str, np.ndarray | None] = {}
    xir: dict[str, tuple | None] = {}
    for s in series:
        lvls = [lv for lv in ladder if lv.series == s and data[lv.name] is not None]
        evalx[s] = xir[s] = None
        if ref_kind == "marching":
            refs[s] = RunData.load(ref_level.folder)
        elif ref_kind == "run":
            refs[s] = RunData.load(Path(reference))
        elif len(lvls) >= 2:
            f_, c_ = data[lvls[-1].name], data[lvls[-2].name]
            refs[s] = Richardson(f_, c_, richardson_order, lvls[-1].n / lvls[-2].n)
            evalx[s] = data[lvls[0].name].profiles["x"]
            ranges = [data[lv.name].xi_range() for lv in lvls]
            xir[s] = (max(r[0] for r in ranges), min(r[1] for r in ranges))
        else:
            refs[s] = None
    for lv in ladder:
        d = data[lv.name]
        rec = process.get(lv.name) or _read_process(lv)
        row = {"series": lv.series, "method": lv.method, "label": lv.label, "resolution_n": lv.n,
               "nx": lv.overrides.get("nx", ""), "nxi": lv.overrides["nxi"],
               "degree": lv.overrides.get("degree", ""), "supg": lv.overrides.get("supg", ""),
               "surface_grading": lv.case.numerics.surface_grading,
               "rtol": lv.overrides.get("rtol", "") if lv.method == "marching" else "",
               "dx": lv.overrides.get("dx", "") or "",
               "status": "ok" if d is not None else "failed", "reference": ref_kind}
        if d is not None:
            s = d.summary
            row.update({"unknowns": s.get("unknowns"), "newton_iterations": s.get("newton_iterations"),
                        "steps": (s.get("mesh") or {}).get("steps", ""),
                        "wall_time_s": s.get("wall_time_s"),
                        "process_wall_s": rec.get("process_wall_s", ""),
                        "peak_memory_mb": rec.get("process_peak_memory_mb", s.get("peak_memory_mb", ""))})
            ref = refs.get(lv.series)
            if ref is not None:
                e = errors(d, ref, length, evalx[lv.series], xir[lv.series])
                for k in keys:
                    row[f"err_{k}"] = e.get(k)
        rows.append(row)
    orders: dict[str, dict[str, list]] = {}
    for s in series:
        srows = [r for r in rows if r["series"] == s]
        orders[s] = {}
        for k in keys:
            col = []
            for i, r in enumerate(srows):
                o = None if i == 0 else observed_order(srows[i - 1].get(f"err_{k}"), r.get(f"err_{k}"),
                                                       srows[i - 1]["resolution_n"], r["resolution_n"])
                r[f"order_{k}"] = o
                if i:
                    col.append(o)
            orders[s][k] = col
    ref_est = reference_error_estimate(rows, ref_level)
    if ref_est:
        log("reference error estimate (finest marching level's error / ((nxi_ref/nxi)^2 - 1), order 2 "
            "assumed): " + ", ".join(f"{k} {v:.1e}" for k, v in ref_est.items() if k in PLOT_KEYS))
    _write_outputs(root, case, rows, keys, orders, ref_kind, ref_text, ref_level, series, ref_est)
    return StudyResult(root, rows, orders, ref_text, failed)


def reference_error_estimate(rows, ref_level) -> dict:
    """The marching reference's own error, from the finest marching level (order 2 assumed)."""
    if ref_level is None:
        return {}
    march = [r for r in rows if r["series"] == "marching" and r["status"] == "ok"]
    if not march:
        return {}
    fin = march[-1]
    w = (ref_level.n / fin["resolution_n"]) ** 2 - 1.0
    return {k[4:]: v / w for k, v in fin.items() if k.startswith("err_") and v is not None}


def _read_process(lv: Level) -> dict:
    p = _process_file(lv)
    try:
        return json.loads(p.read_text()) if p.is_file() else {}
    except (OSError, ValueError):
        return {}


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    tmp.write_text(text)
    tmp.replace(path)


def _write_outputs(root, case, rows, keys, orders, ref_kind, ref_text, ref_level, series, ref_est) -> None:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r.get(k) is None else (repr(r[k]) if isinstance(r.get(k), float) else r[k])
                    for k in cols})
    _atomic_text(root / "study.csv", buf.getvalue())
    ref_info = {"kind": ref_kind, "description": ref_text}
    if ref_level is not None:
        rs = json.loads((ref_level.folder / SUMMARY).read_text())
        rp = _read_process(ref_level)
        ref_info.update({"folder": str(ref_level.folder), "numerics": ref_level.overrides,
                         "wall_time_s": rs.get("wall_time_s"), "unknowns": rs.get("unknowns"),
                         "process_wall_s": rp.get("process_wall_s"),
                         "peak_memory_mb": rp.get("process_peak_memory_mb")})
    if ref_est:
        ref_info["error_estimate"] = ref_est
        ref_info["error_estimate_basis"] = ("finest marching level's error / ((nxi_ref/nxi_finest)^2 - 1): "
                                            "order 2 assumed; an estimate, not a bound")
    figs = plot_study(root, rows, keys, series, ref_text, case.name)
    report = {"case": case.name, "scene": case.scene, "reference": ref_info, "series": series,
              "quantities": keys,
              "error_definitions": {"h, v_avg": "max relative over x", "ycom_H, ycom_L, dycom": "max absolute over x",
                                    "L_flow, L_seg": "absolute", "u, f": "max absolute over xi at x/L in "
                                    + ", ".join(f"{s:g}" for s in STATIONS) + " (u, f: max over the stations)",
                                    "u_L1, f_L1": "mean absolute over xi (401 uniform points of the common xi "
                                    "range), max over the stations"},
              "order_definition": "log(e_{k-1}/e_k)/log(n_k/n_{k-1}); n = sqrt(nx nxi) degree (FEM), nxi (marching)",
              "orders": orders, "levels": rows, "files": ["study.csv", *figs]}
    tmp = root / f".study.json.partial-{os.getpid()}"
    write_json(tmp, report)
    tmp.replace(root / "study.json")


PLOT_KEYS = ("h", "v_avg", "ycom_H", "ycom_L", "dycom", "L_flow", "L_seg", "u", "f", "f_L1")
LABELS = {"h": "h(x): max rel", "v_avg": "v_avg(x): max rel", "ycom_H": "y_com,H: max abs",
          "ycom_L": "y_com,L: max abs", "dycom": "Δy_com: max abs", "L_flow": "L_flow: abs",
          "L_seg": "L_seg: abs", "u": "u at stations: max abs", "f": "f at stations: max abs",
          "f_L1": "f at stations: xi-mean abs"}


def plot_study(root: Path, rows, keys, series, ref_text: str, name: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    qs = [k for k in PLOT_KEYS if k in keys and any(r.get(f"err_{k}") for r in rows)]
    if not qs:
        return []
    written = []
    for xkey, xlabel, fname in (("wall_time_s", "wall time [s]", "work_precision.png"),
                                ("unknowns", "unknowns", "error_vs_resolution.png")):
        ncol = min(3, len(qs))
        nrow = math.ceil(len(qs) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
        for ax, q in zip(axes.flat, qs):
            for s in series:
                pts = [(r[xkey], r[f"err_{q}"], r["label"]) for r in rows
                       if r["series"] == s and r.get(f"err_{q}") and r.get(xkey)]
                if not pts:
                    continue
                xs, ys, labs = zip(*pts)
                ax.loglog(xs, ys, "o-", label=s)
                for x_, y_, l_ in pts:
                    ax.annotate(l_, (x_, y_), textcoords="offset points", xytext=(3, 3), fontsize=6)
            ax.set_title(LABELS[q], fontsize=9)
            ax.set_xlabel(xlabel, fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
            ax.tick_params(labelsize=7)
        for ax in list(axes.flat)[len(qs):]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"{name}: error vs {xlabel.split(' [')[0]}; reference: {ref_text.split(' (')[0]}",
                     fontsize=9)
        fig.tight_layout()
        tmp = root / f".{fname}.partial-{os.getpid()}.png"
        fig.savefig(tmp, dpi=110)
        plt.close(fig)
        tmp.replace(root / fname)
        written.append(fname)
    return written


def orders_table(result: StudyResult, keys=PLOT_KEYS) -> list[str]:
    """Text lines: per series and quantity, the observed orders between successive levels."""
    lines = []
    for s, per in result.orders.items():
        labels = [r["label"] for r in result.rows if r["series"] == s]
        lines.append(f"{s} ({' -> '.join(labels)}):")
        for k in keys:
            if k not in per:
                continue
            os_ = per[k]
            if all(o is None for o in os_):
                continue
            lines.append(f"  {k:8s} " + "  ".join("   --" if o is None else f"{o:5.2f}" for o in os_))
    return lines


def markdown_table(result: StudyResult, keys=("h", "v_avg", "dycom", "L_flow", "L_seg", "f", "f_L1")) -> str:
    keys = [k for k in keys if any(r.get(f"err_{k}") is not None for r in result.rows)]
    head = ["series", "level", "unknowns", "Newton its", "wall [s]", "peak MB"] + [f"err {k}" for k in keys]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result.rows:
        def f(v, fmt):
            return "—" if v in (None, "") else format(v, fmt)
        cells = [r["series"], r["label"], f(r.get("unknowns"), "d"), f(r.get("newton_iterations"), "d"),
                 f(r.get("wall_time_s"), ".1f"), f(r.get("peak_memory_mb"), ".0f")]
        for k in keys:
            e, o = r.get(f"err_{k}"), r.get(f"order_{k}")
            cells.append(f(e, ".2e") + ("" if o is None else f" ({o:.2f})"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


