"""Convergence studies: a case on a ladder of resolutions per method, error against run time.

``chutefem study CASE.yaml`` solves the case on a ladder of resolutions for
each requested series and tabulates, per level, its cost (unknowns, Newton
iterations, wall time, peak memory) and its error in every published quantity
against one stated reference:

========== ==============================================================
series     ladder (level k = 0, 1, ...; doubling)
========== ==============================================================
fem        nx x nxi = (nx, nxi) * 2^(k-1) of the case (62x25, 125x50,
           250x100 for the default case) or ``--fem-coarse`` * 2^k;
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
condition for second order (docs/accuracy-and-cost.md) in nxi); ``--marching-grading`` overrides.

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
0.5 L and L (``Solution.field_at``; ``u``/``f`` is the max over the stations),
and ``u_L1``/``f_L1``, their mean absolute error over xi (max over the
stations): the max-norm of f does not converge under refinement where the
free-surface layer f ~ (1 - xi)^A is unresolved, its xi-mean does.
Observed order between levels k-1 and k: log(e_{k-1}/e_k) / log(n_k/n_{k-1}),
n = sqrt(nx nxi) degree (FEM) or nxi (marching).

Every level is an ordinary run, ``<out>/<series>/<label>/``, solved in its
own process (``chutefem run``, runs/batch.run_child), so that its wall time and
peak memory (the child's peak resident set, ``os.wait4``) are its own. Every level's
case is validated (schema, scene rules, the method's options) and the flowing window
checked before the first solve. The batch engine (runs/batch.py) makes the study
resumable: into an existing folder it needs ``reuse`` (keep the levels whose folder
holds this very case and method, solve the rest) or ``force`` (solve every level
again); a level holding another case is replaced only with ``force``. The options
of a study are one frozen :class:`StudySpec`. Outputs: ``study.csv``, ``study.json``, ``work_precision.png`` (error vs
wall time, log-log, one panel per quantity, one line per series) and
``error_vs_resolution.png``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..errors import InputError, SolverError
from ..loading import case_from_dict
from ..schema import Case
from ..solution import Solution
from .batch import Existing, Job, check_reuse, process_file, run_child, run_jobs, state
from .difference import STATIONS
from .dispatch import check_method
from .folder import SUMMARY, atomic_file, check_target, default_run_dir, read_run, write_json, write_text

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


class StudySpec(BaseModel):
    """The options of a study (``chutefem study``), validated up front like a case."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    methods: tuple[str, ...] = Field(DEFAULT_SERIES, description="the series, in order")
    levels: int | None = Field(None, ge=2, description="levels per series (default: fem 3, marching 4)")
    reference: str = Field("marching", description="marching | richardson | a run folder")
    reference_nxi: int | None = Field(None, ge=2, description="nxi of the marching reference")
    richardson_order: float = Field(2.0, gt=0.0, description="order assumed by --reference richardson")
    fem_coarse: tuple[int, int] | None = Field(None, description="coarsest FEM mesh NXxNXI")
    marching_coarse: int | None = Field(None, ge=2, description="coarsest marching nxi")
    marching_grading: float | None = Field(None, ge=1.0, description="surface grading of marching runs")
    marching_dx0: float | None = Field(None, gt=0.0, description="coarsest fixed step of the marching-dx series")

    @field_validator("methods", mode="before")
    @classmethod
    def _series(cls, v):
        if isinstance(v, str):
            v = [s.strip() for s in v.split(",") if s.strip()]
        for s in v:
            if s not in SERIES:
                raise ValueError(f"unknown series {s!r}; use a comma list of {', '.join(SERIES)}")
        return v

    @field_validator("fem_coarse", mode="before")
    @classmethod
    def _resolution(cls, v):
        if isinstance(v, str):
            try:
                a, b = v.lower().split("x")
                return int(a), int(b)
            except ValueError:
                raise ValueError(f"{v!r}: expected NXxNXI, e.g. 125x12") from None
        return v

    @model_validator(mode="after")
    def _some_series(self):
        if not self.methods:
            raise ValueError("methods is empty; give e.g. fem,marching")
        return self

    @classmethod
    def from_options(cls, **options) -> StudySpec:
        """From the command's options (None: the default); a bad one is an InputError naming it."""
        try:
            return cls(**{k: v for k, v in options.items() if v is not None})
        except ValidationError as err:
            msgs = [f"--{'-'.join(str(p) for p in e['loc'][:1]).replace('_', '-') or 'methods'}: "
                    f"{e['msg'].removeprefix('Value error, ')}" for e in err.errors()]
            raise InputError("invalid study options: " + "; ".join(msgs)) from None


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

    @property
    def job(self) -> Job:
        return Job(self.name, self.case, self.method, self.folder)


def _scaled(v: int, e: int) -> int:
    return max(2, int(math.floor(v * 2.0 ** e + 1e-9)))


def _marching_grading(case: Case, grading: float | None) -> float:
    if grading is not None:
        return grading
    g = case.numerics.surface_grading
    return GRADED if case.has_species and g == 1.0 else g


def build_ladder(case: Case, spec: StudySpec) -> list[Level]:
    """The levels of every series, coarse to fine (not yet bound to a folder)."""
    out: list[Level] = []
    for s in spec.methods:
        nlev = spec.levels if spec.levels is not None else DEFAULT_LEVELS[s]
        out += _fem_levels(case, spec, s, nlev) if s.startswith("fem") else _marching_levels(case, spec, s, nlev)
    return out


def _fem_levels(case: Case, spec: StudySpec, s: str, nlev: int) -> list[Level]:
    num = case.numerics
    (nx0, nxi0), e0 = (spec.fem_coarse, 0) if spec.fem_coarse is not None else ((num.nx, num.nxi), -1)
    degree = 2 if s == "fem-p2" else num.degree
    shift = -1 if s == "fem-p2" else 0  # same unknowns as the degree-1 ladder
    supg = {"fem-supg": True, "fem-galerkin": False}.get(s, num.supg)
    scheme = {"fem-logit": "galerkin", "fem-p2": "auto"}.get(s, num.species_scheme)
    out = []
    for k in range(nlev):
        nx, nxi = _scaled(nx0, e0 + k + shift), _scaled(nxi0, e0 + k + shift)
        out.append(Level(s, "fem", f"{nx}x{nxi}",
                         {"nx": nx, "nxi": nxi, "degree": degree, "supg": supg, "species_scheme": scheme},
                         math.sqrt(nx * nxi) * degree))
    return out


def _marching_levels(case: Case, spec: StudySpec, s: str, nlev: int) -> list[Level]:
    num = case.numerics
    n0 = spec.marching_coarse if spec.marching_coarse is not None else num.nxi
    g = _marching_grading(case, spec.marching_grading)
    # fixed steps must resolve the inlet layer (a few h0 long) from the first level:
    # dx_0 = h0/10 unless given (not L-based: BDF2 on an unresolved stiff inlet layer
    # shows order ~1 in max over x)
    dx0 = spec.marching_dx0 if spec.marching_dx0 is not None else case.inlet.height / 10
    out = []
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


def reference_level(case: Case, ladder: list[Level], spec: StudySpec) -> Level:
    """The default reference: a marching solve finer than every marching level."""
    march = [lv for lv in ladder if lv.method == "marching"]
    if march:
        finest_n = max(lv.overrides["nxi"] for lv in march)
        rtol = min(lv.overrides.get("rtol") or case.numerics.rtol for lv in march)
    else:  # FEM-only study: as if the default marching ladder had run
        finest_n = case.numerics.nxi * 2 ** (DEFAULT_LEVELS["marching"] - 1)
        rtol = case.numerics.rtol / 4 ** (DEFAULT_LEVELS["marching"] - 1)
    n = spec.reference_nxi if spec.reference_nxi is not None else REF_FACTOR * finest_n
    ov = {"nxi": n, "surface_grading": _marching_grading(case, spec.marching_grading), "rtol": rtol / 16, "dx": None}
    return Level("reference", "marching", f"marching-nxi{n}", ov, float(n))


def _bind(lv: Level, case: Case, root: Path) -> Level:
    """The level's case (the study's case with the level's numerics) and folder."""
    data = json.loads(json.dumps(case.model_dump(mode="json")))
    num = dict(data.get("numerics") or {})
    for k, v in lv.overrides.items():
        if v is None:
            num.pop(k, None)
        else:
            num[k] = v
    data["numerics"] = num
    lv.case = case_from_dict(data, f"case '{case.name}' (study level {lv.name})", None)
    lv.folder = root / lv.series / lv.label
    return lv


# -- errors ---------------------------------------------------------------------

@dataclass
class Richardson:
    """q_f + (q_f - q_c)/(2^p - 1) from the two finest levels of one series (read back as Solutions)."""

    fine: Solution
    coarse: Solution
    p: float
    ratio: float = 2.0

    @property
    def _w(self):
        return 1.0 / (self.ratio ** self.p - 1.0)

    def _mix(self, a, b):
        return None if a is None or b is None else a + (a - b) * self._w

    def profile(self, key, x):
        return self._mix(self.fine.profile(key, x), self.coarse.profile(key, x))

    def field_at(self, name, x, xi):
        return self._mix(self.fine.field_at(name, x, xi), self.coarse.field_at(name, x, xi))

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


def errors(run: Solution, ref, length: float, x: np.ndarray | None = None, xi_range=None) -> dict:
    """Errors of ``run`` against ``ref`` (a Solution or a Richardson) at columns ``x`` (default:
    the run's own)."""
    x = run.profiles.x if x is None else x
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
            a, b = run.field_at(name, s * length, xi), ref.field_at(name, s * length, xi)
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


@dataclass(frozen=True)
class Reference:
    """What the errors are measured against: kind marching (``level``, a finer run of this
    study), richardson (per series) or run (the folder ``path``)."""

    kind: str
    text: str
    level: Level | None = None
    path: Path | None = None


def run_study(case: Case, spec: StudySpec, out_dir: Path | None = None, force: bool = False, progress=None,
              log: Callable = print, reuse: bool = False) -> StudyResult:
    """Solve every level (``reuse``: not those finished in ``out_dir``; ``force``: replace what is
    there, runs/batch.check_reuse), measure, write the tables and plots."""
    case.check_flowing_window()
    root = Path(out_dir) if out_dir is not None else default_run_dir(case.name, "study")
    ladder = [_bind(lv, case, root) for lv in build_ladder(case, spec)]
    ref = _reference(case, spec, ladder, root)
    todo = ([ref.level] if ref.level is not None else []) + ladder
    for lv in todo:
        check_method(lv.method, lv.case)
    check_reuse([lv.job for lv in todo], root, Existing(reuse, force), "study", "level")
    check_target(root, True)
    root.mkdir(parents=True, exist_ok=True)
    redo = force and not reuse
    done0 = 0 if redo else sum(state(lv.job)[0] == "finished" for lv in todo)
    log(f"study of '{case.name}' ({case.scene}): {len(ladder)} levels in {', '.join(spec.methods)}; "
        f"{done0} of {len(todo)} runs already finished in {root}/")
    log(f"reference: {ref.text}")
    failed = _run_levels(todo, ref.level, redo, progress, log)
    keys = error_keys(case.scene)
    rows = _rows(case, spec, ladder, ref, failed, keys)
    orders = _orders(rows, spec.methods, keys)
    ref_est = reference_error_estimate(rows, ref.level)
    if ref_est:
        log("reference error estimate (finest marching level's error / ((nxi_ref/nxi)^2 - 1), order 2 "
            "assumed): " + ", ".join(f"{k} {v:.1e}" for k, v in ref_est.items() if k in PLOT_KEYS))
    result = StudyResult(root, rows, orders, ref.text, failed)
    _write_outputs(result, case, spec, keys, ref, ref_est)
    return result


def _reference(case: Case, spec: StudySpec, ladder: list[Level], root: Path) -> Reference:
    if spec.reference == "marching":
        lv = _bind(reference_level(case, ladder, spec), case, root)
        return Reference("marching", f"marching nxi {lv.overrides['nxi']}, surface_grading "
                         f"{lv.overrides['surface_grading']:g}, rtol {lv.overrides['rtol']:.3g} "
                         f"({lv.folder}); the marching method is second order and cheap", level=lv)
    if spec.reference == "richardson":
        return Reference("richardson", f"Richardson extrapolation of each series' two finest levels, assumed "
                         f"order {spec.richardson_order:g}, at the series' coarsest columns")
    path = Path(spec.reference)
    read_run(path)  # fail before any solve
    return Reference("run", f"the run in {path}", path=path)


def _run_levels(todo: list[Level], reference: Level | None, force: bool, progress, log: Callable) -> list[str]:
    """Solve what is not finished (the ``reference`` first: if it fails, the study stops); the
    names of the levels that failed."""
    runner = partial(_run_level, reference=reference.name if reference is not None else None)
    records = run_jobs([lv.job for lv in todo], runner, force=force, progress=progress, log=log)
    failed = [lv.name for lv in todo if records[lv.name]["status"] != "ok"]
    for name in failed:
        log(f"  {name} failed: {records[name]['error']} (log: {records[name].get('log')})")
    return failed


def _run_level(job: Job, replace: bool, reference: str | None) -> dict:
    rec = run_child(job, replace)
    if rec["status"] != "ok" and job.name == reference:
        raise SolverError(f"the reference run {job.name} failed: {rec['error']} (log: {rec['log']})")
    return rec


def _rows(case: Case, spec: StudySpec, ladder: list[Level], ref: Reference, failed: list[str], keys) -> list[dict]:
    """One row per level: its resolution, cost and errors against the reference."""
    data = {lv.name: read_run(lv.folder) if lv.name not in failed and state(lv.job)[0] == "finished" else None
            for lv in ladder}
    refs = {s: _series_reference(s, ladder, data, ref, spec) for s in spec.methods}
    rows = []
    for lv in ladder:
        d = data[lv.name]
        row = {"series": lv.series, "method": lv.method, "label": lv.label, "resolution_n": lv.n,
               "nx": lv.overrides.get("nx", ""), "nxi": lv.overrides["nxi"],
               "degree": lv.overrides.get("degree", ""), "supg": lv.overrides.get("supg", ""),
               "surface_grading": lv.case.numerics.surface_grading,
               "rtol": lv.overrides.get("rtol", "") if lv.method == "marching" else "",
               "dx": lv.overrides.get("dx", "") or "",
               "status": "ok" if d is not None else "failed", "reference": ref.kind}
        if d is not None:
            s, rec = d.summary, _read_process(lv)
            row.update({"unknowns": s.get("unknowns"), "newton_iterations": s.get("newton_iterations"),
                        "steps": (s.get("mesh") or {}).get("steps", ""),
                        "wall_time_s": s.get("wall_time_s"),
                        "process_wall_s": rec.get("process_wall_s", ""),
                        "peak_memory_mb": rec.get("process_peak_memory_mb", s.get("peak_memory_mb", ""))})
            against, x, xir = refs[lv.series]
            if against is not None:
                e = errors(d, against, case.chute.length, x, xir)
                row.update({f"err_{k}": e.get(k) for k in keys})
        rows.append(row)
    return rows


def _series_reference(s: str, ladder: list[Level], data: dict, ref: Reference, spec: StudySpec):
    """(what series ``s`` is measured against, the columns, the xi range): None where a
    Richardson reference lacks two finished levels."""
    if ref.kind == "marching":
        return read_run(ref.level.folder), None, None
    if ref.kind == "run":
        return read_run(ref.path), None, None
    lvls = [lv for lv in ladder if lv.series == s and data[lv.name] is not None]
    if len(lvls) < 2:
        return None, None, None
    fine, coarse = data[lvls[-1].name], data[lvls[-2].name]
    ranges = [data[lv.name].xi_range() for lv in lvls]
    return (Richardson(fine, coarse, spec.richardson_order, lvls[-1].n / lvls[-2].n), data[lvls[0].name].profiles.x,
            (max(r[0] for r in ranges), min(r[1] for r in ranges)))


def _orders(rows: list[dict], series, keys) -> dict[str, dict[str, list]]:
    """Observed orders between successive levels, per series and quantity (also set in the rows)."""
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
    return orders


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
    p = process_file(lv.job)
    try:
        return json.loads(p.read_text()) if p.is_file() else {}
    except (OSError, ValueError):
        return {}


def _write_outputs(result: StudyResult, case: Case, spec: StudySpec, keys, ref: Reference, ref_est: dict) -> None:
    root, rows = result.out, result.rows
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r.get(k) is None else (repr(r[k]) if isinstance(r.get(k), float) else r[k])
                    for k in cols})
    write_text(root / "study.csv", buf.getvalue())
    figs = plot_study(root, rows, keys, spec.methods, ref.text, case.name)
    report = {"case": case.name, "scene": case.scene, "reference": _reference_info(ref, ref_est),
              "series": list(spec.methods), "quantities": keys,
              "error_definitions": {"h, v_avg": "max relative over x", "ycom_H, ycom_L, dycom": "max absolute over x",
                                    "L_flow, L_seg": "absolute", "u, f": "max absolute over xi at x/L in "
                                    + ", ".join(f"{s:g}" for s in STATIONS) + " (u, f: max over the stations)",
                                    "u_L1, f_L1": "mean absolute over xi (401 uniform points of the common xi "
                                    "range), max over the stations"},
              "order_definition": "log(e_{k-1}/e_k)/log(n_k/n_{k-1}); n = sqrt(nx nxi) degree (FEM), nxi (marching)",
              "orders": result.orders, "levels": rows, "files": ["study.csv", *figs]}
    write_json(root / "study.json", report)


def _reference_info(ref: Reference, ref_est: dict) -> dict:
    info = {"kind": ref.kind, "description": ref.text}
    if ref.level is not None:
        rs = json.loads((ref.level.folder / SUMMARY).read_text())
        rp = _read_process(ref.level)
        info.update({"folder": str(ref.level.folder), "numerics": ref.level.overrides,
                     "wall_time_s": rs.get("wall_time_s"), "unknowns": rs.get("unknowns"),
                     "process_wall_s": rp.get("process_wall_s"), "peak_memory_mb": rp.get("process_peak_memory_mb")})
    if ref_est:
        info["error_estimate"] = ref_est
        info["error_estimate_basis"] = ("finest marching level's error / ((nxi_ref/nxi_finest)^2 - 1): "
                                        "order 2 assumed; an estimate, not a bound")
    return info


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
        with atomic_file(root / fname) as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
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


