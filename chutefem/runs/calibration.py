"""``chutefem calibrate``: a bounded least-squares fit of case parameters to measured profiles.

The data, a CSV with the columns ``quantity,x,value`` and optionally ``sigma`` (quantity one of
h, v_avg, ycom_H, ycom_L, dycom; x anywhere in [0, L], where the model's profiles are
interpolated linearly between columns, as profiles.csv is), are fitted by scipy's
``least_squares`` (trust-region reflective, bounds from the schema's constraints:
parameters.bounds) from the case's values, with the residuals (model - value) / sigma
(sigma = 1 without the column) and their exact Jacobian (fem/sensitivity.py: forward or adjoint,
the cheaper). Every evaluation is a Newton solve on the same problem object, warm-started from
the last converged state: ChuteProblem.update sets the parameter fields, the Dirichlet data and
Q; no new mesh, no recompilation.

A failed evaluation (Newton did not converge, or the point has no steady flow or breaks a rule
of the schema, e.g. a tan(theta) >= 1) is reported in ``failed_solves`` and handed to
least_squares as non-finite residuals: a rejected step, after which it shrinks its trust region;
the problem goes back to the last converged state. The fitted point is always a converged one.

Standard errors: the Gauss-Newton covariance (J^T J)^-1 at the fit (J of the residuals above),
multiplied by the reduced chi-square s^2 = 2 cost / (m - n) when the data carry no sigma
(then the residuals' own scatter sets the scale); with sigma it is used as it is.

Written into DIR (default runs/<name>/calibration/): ``calibration.json``, ``fitted/`` (the run
folder of the fitted case, runs/folder.py) and ``calibration.png`` (the data against the initial
and the fitted model).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import parameters as params
from ..case_model import build_model
from ..errors import InputError, SolverError
from ..provenance import provenance
from ..schema import Case
from ..solution import Profiles
from .dispatch import quiet
from .folder import check_target, collective_run_dir, default_run_dir, write_json, write_run
from .sensitivity import solve_for_derivatives

XTOL = FTOL = GTOL = 1e-10  # least_squares' tolerances: far below any data's precision, above the solves' noise
FIGURE = "calibration.png"
FITTED = "fitted"


@dataclass(frozen=True)
class ProfileData:
    """Measured profile values: quantity, x, value and sigma (None: not given) per point."""

    quantity: tuple[str, ...]
    x: np.ndarray
    value: np.ndarray
    sigma: np.ndarray | None = None

    @property
    def requests(self) -> list[tuple[str, float]]:
        return list(zip(self.quantity, self.x.tolist()))

    @property
    def weights(self) -> np.ndarray:
        return np.ones_like(self.value) if self.sigma is None else 1.0 / self.sigma


def read_data(path: Path, case: Case) -> ProfileData:
    """The data file, checked against the case (quantities of its scene, x in [0, L]): InputError."""
    path = Path(path)
    where = f"data file {path}"
    if not path.is_file():
        raise InputError(f"{where} does not exist: give a CSV with the columns quantity,x,value (and optionally "
                         "sigma), one row per measured point.")
    with open(path, newline="") as fh:
        rows = list(csv.reader(line for line in fh if line.strip() and not line.lstrip().startswith("#")))
    if not rows:
        raise InputError(f"{where} is empty: it needs the header quantity,x,value[,sigma] and at least one row.")
    header = [h.strip() for h in rows[0]]
    if header[:3] != ["quantity", "x", "value"] or header[3:] not in ([], ["sigma"]):
        raise InputError(f"{where}: the header must be quantity,x,value or quantity,x,value,sigma, not "
                         f"{','.join(header)}.")
    allowed = params.quantities(case)
    L = case.chute.length
    q, x, v, s = [], [], [], []
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"{where}, line {n}: {len(row)} fields, the header has {len(header)}.")
        name = row[0].strip()
        if name not in allowed:
            extra = " (scene flow has no f field: only h and v_avg)" if name in params.QUANTITIES else ""
            raise InputError(f"{where}, line {n}: quantity {name!r} is not one of {', '.join(allowed)}{extra}.")
        try:
            nums = [float(c) for c in row[1:]]
        except ValueError:
            raise InputError(f"{where}, line {n}: x, value{', sigma' if len(header) == 4 else ''} must be "
                             f"numbers, got {','.join(row[1:])}.") from None
        if not all(math.isfinite(c) for c in nums):
            raise InputError(f"{where}, line {n}: a NaN or infinite number.")
        if not 0.0 <= nums[0] <= L:
            raise InputError(f"{where}, line {n}: x = {nums[0]:g} lies outside the chute [0, {L:g}] "
                             "(chute.length of the case).")
        if len(nums) == 3 and nums[2] <= 0.0:
            raise InputError(f"{where}, line {n}: sigma = {nums[2]:g} must be > 0.")
        q.append(name)
        x.append(nums[0])
        v.append(nums[1])
        s.append(nums[2] if len(nums) == 3 else None)
    if not q:
        raise InputError(f"{where} has a header but no data rows.")
    sigma = np.array(s, float) if len(header) == 4 else None
    return ProfileData(tuple(q), np.array(x, float), np.array(v, float), sigma)


def fit_bounds(keys) -> tuple[np.ndarray, np.ndarray]:
    """least_squares' (closed) bounds from the schema's: an open bound moved inside by one ulp."""
    lo, hi = [], []
    for k in keys:
        a, b, a_open, b_open = params.bounds(k)
        lo.append(np.nextafter(a, np.inf) if a_open and math.isfinite(a) else a)
        hi.append(np.nextafter(b, -np.inf) if b_open and math.isfinite(b) else b)
    return np.array(lo), np.array(hi)


class Fit:
    """The residuals and Jacobian of one calibration, on one problem object."""

    def __init__(self, case: Case, keys: tuple[str, ...], data: ProfileData, comm, log: Callable = quiet):
        from ..fem.sensitivity import Sensitivity

        self.case0, self.keys, self.data, self.log = case, keys, data, log
        self.nw, self.report, self.solve_wall = solve_for_derivatives(case, keys, comm, log)
        self.sens = Sensitivity(self.nw)
        self.p0 = np.array([params.value(case, k) for k in keys])
        self.current = tuple(self.p0)
        self.states = {self.current: self.nw.x.copy()}
        self.last_good = self.current
        self.solves, self.newton_iterations, self.failed = 1, self.report.newton_iterations, []
        self.initial_profiles = self.profiles()

    def case_at(self, p) -> Case:
        return params.with_values(self.case0, dict(zip(self.keys, map(float, p))))

    def converge(self, p) -> bool:
        """Make the problem converged at p (warm start); False (recorded) if it cannot be."""
        p = tuple(map(float, p))
        if p == self.current:
            return True
        point = dict(zip(self.keys, p))
        try:
            model = build_model(self.case_at(p))  # (refuses a point outside the flowing window)
        except InputError as exc:
            self.failed.append({"point": point, "reason": str(exc)})
            self.log(f"  calibrate: {point} refused: {exc}")
            return False
        self.nw.problem.update(model)
        start = self.states.get(p, self.states[self.last_good]).copy()
        its, reason = self.nw.solve(start)
        start.destroy()
        self.solves += 1
        self.newton_iterations += int(its)
        if reason <= 0:
            self.current = None
            self.failed.append({"point": point, "reason": f"Newton did not converge (SNES reason {reason}, "
                                                          f"{its} iterations) from the last converged state"})
            self.log(f"  calibrate: Newton failed at {point} (reason {reason}); the step is rejected")
            return False
        self.current = self.last_good = p
        self.states.setdefault(p, self.nw.x.copy())
        self.log(f"  calibrate: {', '.join(f'{k} = {v:.10g}' for k, v in point.items())}: "
                 f"converged in {its} Newton iterations")
        return True

    def residuals(self, p) -> np.ndarray:
        if not self.converge(p):
            return np.full(self.data.value.size, np.nan)
        return (self.sens.outputs(self.data.requests) - self.data.value) * self.data.weights

    def jacobian(self, p) -> np.ndarray:
        if not self.converge(p):  # an accepted point converged before: cannot happen unless the solver broke
            raise SolverError(f"calibrate: the solve at the accepted point {dict(zip(self.keys, p))} failed again")
        res = self.sens.sensitivities(self.data.requests, self.keys)
        return res.derivatives * self.data.weights[:, None]

    def profiles(self) -> Profiles:
        """The profiles of the current state (all columns), for the figure."""
        from ..fem.diagnostics import profiles_from  # dolfinx only once a calibration runs

        c = self.sens.columns()
        return profiles_from(self.nw.problem, c["h"], c)

    def release(self) -> None:
        for v in self.states.values():
            v.destroy()
        self.sens.release()
        self.nw.release()


def covariance(J: np.ndarray, cost: float, scaled_by_sigma: bool) -> np.ndarray:
    """Gauss-Newton covariance (J^T J)^-1 (by SVD; inf where J is rank-deficient), times
    s^2 = 2 cost / (m - n) unless the residuals are already scaled by the data's sigma."""
    m, n = J.shape
    _, s, VT = np.linalg.svd(J, full_matrices=False)
    tiny = s <= np.finfo(float).eps * max(J.shape) * (s[0] if s.size else 0.0)
    inv = np.where(tiny, np.inf, 1.0 / np.where(tiny, 1.0, s) ** 2)
    cov = (VT.T * inv) @ VT if not tiny.any() else np.full((n, n), np.inf)
    if not scaled_by_sigma:
        cov = cov * (2.0 * cost / (m - n) if m > n else np.inf)
    return cov


def least_squares_fit(fit: Fit, max_nfev: int | None = None) -> dict:
    """least_squares on ``fit`` (its current data) from the case's values: the result dict."""
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    data, keys = fit.data, fit.keys
    lo, hi = fit_bounds(keys)
    r0 = fit.residuals(fit.p0)
    res = least_squares(fit.residuals, np.clip(fit.p0, lo, hi), jac=fit.jacobian, bounds=(lo, hi),
                        method="trf", x_scale="jac", xtol=XTOL, ftol=FTOL, gtol=GTOL, max_nfev=max_nfev)
    if not fit.converge(res.x):  # the point least_squares returns is an accepted, converged one
        raise SolverError("calibrate: the solve at the fitted point failed")
    cov = covariance(res.jac, res.cost, data.sigma is not None)
    stderr = np.sqrt(np.diag(cov))
    m, n = data.value.size, len(keys)
    sd = np.where(np.isfinite(stderr) & (stderr > 0), stderr, np.nan)
    corr = cov / np.outer(sd, sd)
    return {
        "fit": list(keys),
        "initial": dict(zip(keys, fit.p0.tolist())),
        "fitted": dict(zip(keys, res.x.tolist())),
        "stderr": {k: (float(v) if math.isfinite(v) else None) for k, v in zip(keys, stderr)},
        "stderr_basis": "sigma of the data" if data.sigma is not None else "residual scatter (no sigma given)",
        "correlation": [[float(c) if math.isfinite(c) else None for c in row] for row in corr],
        "bounds": {k: [float(a), float(b)] for k, a, b in zip(keys, lo, hi)},
        "at_bound": [k for k, v, a, b in zip(keys, res.x, lo, hi) if v <= a or v >= b],
        "cost": float(res.cost), "initial_cost": float(0.5 * np.sum(r0**2)),
        "chi2_reduced": float(2.0 * res.cost / (m - n)) if m > n else None,
        "data_points": m, "iterations": int(res.njev), "evaluations": int(res.nfev),
        "solves": fit.solves, "newton_iterations": fit.newton_iterations,
        "failed_solves": list(fit.failed), "converged": bool(res.success),
        "status": int(res.status), "message": str(res.message),
        "wall_time_s": time.perf_counter() - t0, "first_solve_wall_s": fit.solve_wall,
        "derivatives": fit.sens.cost.as_dict(),
        "residuals": (res.fun / data.weights).tolist(),
        "jacobian": (res.jac / data.weights[:, None]).tolist(),
    }


def calibrate(case: Case, data: ProfileData, keys, comm=None, log: Callable = print, max_nfev: int | None = None):
    """Fit ``keys`` of ``case`` to ``data``: (result dict, the Fit at the fitted point; release it)."""
    from mpi4py import MPI

    comm = comm if comm is not None else MPI.COMM_WORLD
    keys = params.check_all(case, keys)
    if data.value.size < len(keys):
        raise InputError(f"{len(keys)} parameters cannot be fitted to {data.value.size} data point(s): give at "
                         "least as many points as parameters (more, for standard errors without sigma).")
    t0 = time.perf_counter()
    fit = Fit(case, keys, data, comm, log)
    try:
        result = least_squares_fit(fit, max_nfev)
    except BaseException:
        fit.release()
        raise
    result["wall_time_s"] = time.perf_counter() - t0  # the first solve included
    return {"case": case.model_dump(mode="json"), **result}, fit


def run_calibration(case: Case, data_file: Path, keys, out_dir: Path | None = None, force: bool = False,
                    log: Callable = print, comm=None, max_nfev: int | None = None) -> tuple[Path, dict]:
    """``chutefem calibrate``: fit, then write calibration.json, the fitted run folder and the figure."""
    from mpi4py import MPI

    from ..fem.solve import solution_of
    from ..fem.strategy import SolveReport

    started = time.perf_counter()
    comm = comm if comm is not None else MPI.COMM_WORLD
    say = log if comm.rank == 0 else quiet
    keys = params.check_all(case, keys)
    data = read_data(data_file, case)
    target = Path(out_dir) if out_dir is not None else default_run_dir(case.name, "calibration")
    check_target(target, force, comm)
    result, fit = calibrate(case, data, keys, comm, say, max_nfev)
    try:
        result["data"] = str(data_file)
        result["run"] = FITTED
        result["figure"] = FIGURE
        result["provenance"] = provenance(comm.size)
        pb = fit.nw.problem
        stages = [*fit.report.stages, {"kind": "calibration", "mesh": pb.grid.label, "r": pb.r,
                                       "iterations": fit.newton_iterations - fit.report.newton_iterations,
                                       "converged": True, "reason": 0, "residuals": []}]
        sol = solution_of(fit.case_at(fit.current), fit.nw, SolveReport(stages), result["wall_time_s"])
        fitted_profiles = fit.profiles()
        with collective_run_dir(target, force, comm) as tmp:
            write_run(sol, tmp / FITTED, False, comm, started=started)
            if comm.rank == 0:
                plot(tmp / FIGURE, data, fit.initial_profiles, fitted_profiles, result)
                result["wall_time_total_s"] = time.perf_counter() - started
                write_json(tmp / "calibration.json", result)
    finally:
        fit.release()
    return target, result


def plot(path: Path, data: ProfileData, initial: Profiles, fitted: Profiles, result: dict) -> None:
    """The data against the initial and the fitted model, one panel per quantity."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(data.quantity))
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.4 * len(names)), sharex=True, squeeze=False)
    q = np.array(data.quantity)
    fmt = lambda d: ", ".join(f"{k.split('.')[-1]} = {v:.4g}" for k, v in d.items())
    for ax, name in zip(axes[:, 0], names):
        sel = q == name
        ax.plot(initial.x, getattr(initial, name), "--", color="0.5", label=f"initial ({fmt(result['initial'])})")
        ax.plot(fitted.x, getattr(fitted, name), "-", color="C0", label=f"fitted ({fmt(result['fitted'])})")
        err = None if data.sigma is None else data.sigma[sel]
        ax.errorbar(data.x[sel], data.value[sel], yerr=err, fmt="o", ms=3, color="C3", label="data")
        ax.set_ylabel(name)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("x (d)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)

