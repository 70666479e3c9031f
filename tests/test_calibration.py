"""chutefem calibrate: recovery of synthetic parameters, standard errors that mean what they say,
failed solves survived, bad data files refused.

Synthetic data are the model's own profiles (runs/dispatch.solve of the case with other values,
on the same mesh), so without noise the least-squares minimum is the true point, with zero cost.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SMALL_FEM
from mpi4py import MPI

from chutefem import parameters as params
from chutefem.errors import InputError
from chutefem.loading import load_case
from chutefem.runs import calibration as cal
from chutefem.runs.dispatch import quiet
from chutefem.runs.dispatch import solve as solve_case

TRUE = {"material.a": 0.07, "material.b": 0.05, "material.c": 0.8}
# the recovered values' relative error, the solves' precision over the fit's conditioning (measured <= 1.0e-10)
RECOVERY = 1.45e-10
QUANTITIES = ("h", "v_avg", "dycom")


def synthetic(case, values, n=8, quantities=QUANTITIES):
    """(quantity, x, value) of the model at ``values``: n stations per quantity in (0, L]."""
    sol = solve_case(params.with_values(case, values), "fem", log=quiet, comm=MPI.COMM_SELF)
    xs = np.linspace(case.chute.length / n, case.chute.length, n)
    return [(q, float(x), float(v)) for q in quantities for x, v in zip(xs, sol.profile(q, xs))]


def write_csv(path, rows, sigma=None):
    head = "quantity,x,value" + (",sigma" if sigma is not None else "")
    body = [f"{q},{x!r},{v!r}" + (f",{sigma!r}" if sigma is not None else "") for q, x, v in rows]
    path.write_text("\n".join([head, *body]) + "\n")
    return path


@pytest.mark.slow
def test_recovers_synthetic_a_b_c_without_noise(cli, tmp_path, figures):
    """The calibration recovers synthetic (a, b, c) = (0.07, 0.05, 0.8) from the defaults (0, 0.041, 3), through the
    command.

    From h, v_avg and Delta y_com profiles of the model at the true values: the fitted values
    to the solves' precision."""
    case = load_case("cases/default.yaml", SMALL_FEM)
    data = write_csv(tmp_path / "data.csv", synthetic(case, TRUE))
    out = tmp_path / "cal"
    args = ["calibrate", "cases/default.yaml", "--data", data, "--out", out]
    for k in TRUE:
        args += ["--fit", k]
    for s in SMALL_FEM:
        args += ["--set", s]
    proc = cli(*args)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    res = json.loads((out / "calibration.json").read_text())
    for key in ("fitted", "stderr", "initial", "cost", "iterations", "solves", "converged", "run"):
        assert key in res
    assert res["converged"] and not res["failed_solves"]
    assert res["initial"] == {"material.a": 0.0, "material.b": 0.041, "material.c": 3.0}
    figures.below("relative error of a, b, c", [abs(res["fitted"][k] / v - 1) for k, v in TRUE.items()], RECOVERY)
    assert res["cost"] < 1e-14 * res["initial_cost"]  # the data are the model at TRUE, to solver precision
    summary = json.loads((out / res["run"] / "summary.json").read_text())  # an ordinary run folder
    assert summary["case"]["material"]["c"] == pytest.approx(TRUE["material.c"], rel=1e-6)
    assert (out / res["figure"]).stat().st_size > 10_000


@pytest.mark.slow
def test_standard_errors_cover_the_truth(figures):
    """The standard errors mean what they say: with Gaussian noise of known sigma, the truth within one standard error
    in ~68 % of 40 fits.

    z = (fit - truth)/stderr has E[z^2] = 1.

    Asserted: per parameter 20..34 hits of 40 (P = 0.99 for a correct stderr; a stderr 2x too small
    covers 38 %, P(>= 20 hits) = 0.08; 2x too large covers 95 %, P(<= 34) = 0.003), and the mean z^2
    over all 80 in [0.6, 1.6] (its sd is ~0.2 here; a stderr 1.5x off gives 2.25 or 0.44). Both the
    sigma-based and the residual-scaled stderr are checked. The seed is fixed: the test is
    deterministic, the bands are what keep a wrong stderr from passing."""
    n_repeats, sigma = 40, 0.01
    keys = ("material.a", "material.c")
    case = load_case("cases/default.yaml", SMALL_FEM)
    truth = {"material.a": 0.07, "material.c": 0.8}
    clean = synthetic(case, truth)
    rng = np.random.default_rng(20261216)
    base = params.with_values(case, truth)  # the fits start at the truth: the estimator does not care
    fit = cal.Fit(base, keys, cal.ProfileData(("h",), np.array([1.0]), np.array([0.0]), np.array([1.0])),
                  MPI.COMM_SELF)
    z_sigma, z_resid = [], []
    try:
        for _ in range(n_repeats):
            noisy = np.array([v for _, _, v in clean]) + sigma * rng.standard_normal(len(clean))
            fit.data = cal.ProfileData(tuple(q for q, _, _ in clean), np.array([x for _, x, _ in clean]), noisy,
                                       np.full(noisy.size, sigma))
            res = cal.least_squares_fit(fit)
            assert res["converged"]
            p = np.array([res["fitted"][k] for k in keys])
            t = np.array([truth[k] for k in keys])
            z_sigma.append((p - t) / np.array([res["stderr"][k] for k in keys]))
            J = np.array(res["jacobian"])  # unweighted: d model / d p at the fit
            cov = cal.covariance(J, 0.5 * float(np.sum(np.square(res["residuals"]))), scaled_by_sigma=False)
            z_resid.append((p - t) / np.sqrt(np.diag(cov)))
    finally:
        fit.release()
    for name, z in (("sigma", np.array(z_sigma)), ("residual", np.array(z_resid))):
        hits = np.sum(np.abs(z) <= 1.0, axis=0)
        figures.within(f"{name}-scaled: fits of 40 with the truth within one stderr (a, c)", hits, 20, 34)
        figures.within(f"{name}-scaled: mean z^2", float(np.mean(z**2)), 0.6, 1.6)


def test_failed_solve_is_reported_and_the_fit_goes_on():
    """A Newton failure at a trial point is a rejected step, recorded; the fit still converges."""
    keys = ("material.c",)
    case = load_case("cases/default.yaml", SMALL_FEM)
    rows = synthetic(case, {"material.c": 1.5}, n=4)
    data = cal.ProfileData(tuple(q for q, _, _ in rows), np.array([x for _, x, _ in rows]),
                           np.array([v for _, _, v in rows]))
    fit = cal.Fit(case, keys, data, MPI.COMM_SELF)
    calls = {"n": 0}
    solve = fit.nw.solve

    def failing_once(xr0, max_it=None):
        calls["n"] += 1
        if calls["n"] == 2:  # the second trial point
            return 0, -5
        return solve(xr0, max_it)

    fit.nw.solve = failing_once
    try:
        res = cal.least_squares_fit(fit)
    finally:
        fit.release()
    assert len(res["failed_solves"]) == 1 and "Newton did not converge" in res["failed_solves"][0]["reason"]
    assert res["converged"] and res["fitted"]["material.c"] == pytest.approx(1.5, rel=1e-6)


@pytest.mark.parametrize("text, words", [
    ("quantity,x,val\nh,1,24\n", "header"),
    ("quantity,x,value\nhh,1,24\n", "'hh' is not one of"),
    ("quantity,x,value\nh,2000,24\n", "outside the chute"),
    ("quantity,x,value,sigma\nh,10,24,0\n", "sigma = 0 must be > 0"),
    ("quantity,x,value\nh,ten,24\n", "must be numbers"),
    ("quantity,x,value\nh,10,nan\n", "NaN"),
    ("quantity,x,value\n", "no data rows"),
])
def test_bad_data_files_are_refused(tmp_path, text, words):
    path = tmp_path / "d.csv"
    path.write_text(text)
    with pytest.raises(InputError) as exc:
        cal.read_data(path, load_case("cases/default.yaml"))
    assert words in str(exc.value)


def test_flow_data_without_f_refused_and_cli_exit_2(cli, tmp_path):
    path = write_csv(tmp_path / "d.csv", [("dycom", 10.0, 0.1)])
    with pytest.raises(InputError, match="scene flow has no f field"):
        cal.read_data(path, load_case("cases/flow.yaml"))
    proc = cli("calibrate", "cases/flow.yaml", "--data", path, "--fit", "material.mu_s", "--out", tmp_path / "o")
    assert proc.returncode == 2 and "dycom" in proc.stderr and "Traceback" not in proc.stderr
    proc = cli("calibrate", "cases/flow.yaml", "--fit", "material.mu_s")
    assert proc.returncode == 2 and "--data" in proc.stderr
