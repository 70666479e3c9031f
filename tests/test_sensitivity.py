"""Exact sensitivities (fem/sensitivity.py) against central differences of converged solves.

For each scene one CI-sized case, and for each class of parameter that applies to it (material,
inclination, inlet, slip), every quantity's derivative at the four stations is compared with the
central difference (o(p + e) - o(p - e)) / 2e of two independent solves of the perturbed case
(runs/dispatch.solve, as ``chutefem run``; its profiles are the ones profiles.csv holds).

The step: e = E_REL |p|. The difference has a truncation error ~ e^2 |o'''| / 6 and a noise
~ delta |o| / e, delta the relative accuracy of a converged solve (Newton stops at |F| ~ 1e-10
after a quadratic step, so delta ~ 1e-12). Measured on these cases the error falls as e^2 down
to e = 1e-5 |p| (2e-5 -> 1e-7 relative for theta and mu_s from e = 1e-4 |p| to 1e-5 |p|), where
both terms are ~1e-7. That difference is the figure each comparison holds, within 1.5x of the
one measured (FD_AGREEMENT): a derivative off by more than the central difference's own error
fails.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SMALL_FEM
from mpi4py import MPI

from chutefem import parameters as params
from chutefem.errors import InputError
from chutefem.loading import load_case
from chutefem.runs.dispatch import quiet
from chutefem.runs.dispatch import solve as solve_case
from chutefem.runs.sensitivity import sensitivity, station_requests

E_REL = 1e-5
# max |derivative - difference| / max over the stations of |difference|, over the quantities and parameters;
# the central difference's own truncation error and noise set it
# (measured 2.9e-8, 1.1e-9, 3.2e-8; 9.9e-10, 5.9e-9, 9.7e-9; ternary 3.2e-9)
FD_AGREEMENT = {"coupled": 4.3e-8, "flow": 1.6e-9, "segregation": 4.7e-8, "model.transport=conservative": 1.45e-9,
                "numerics.species_scheme=galerkin": 8.7e-9, "numerics.degree=2": 1.4e-8, "ternary": 4.8e-9}
FORWARD_ADJOINT = 1.25e-13  # the tangent and adjoint solves' relative residual 1e-14 sets it (measured 8.5e-14)

SCENES = {
    # coupled: every class; slip 0.5 so that a central difference in it stays in the schema (u_b >= 0)
    "coupled": ("cases/default.yaml", SMALL_FEM + ["base.slip_velocity=0.5", "material.a=0.05"],
                ("material.c", "material.density_ratio", "material.a", "chute.theta_deg", "inlet.height",
                 "inlet.velocity.mean", "inlet.concentration.value", "base.slip_velocity")),
    "flow": ("cases/flow.yaml", SMALL_FEM + ["base.slip_velocity=0.5"],
             ("material.mu_s", "chute.theta_deg", "inlet.height", "base.slip_velocity")),
    # segregation: the prescribed flow is frozen data, only b and c enter (the others are refused, below)
    "segregation": ("cases/segregation.yaml", SMALL_FEM, ("material.b", "material.c")),
    # a ternary: a solved species' density, the reference's (it sets every ratio), a solved species' inlet
    # fraction (the reference absorbing it); every species' y_com among the quantities
    "ternary": ("cases/ternary.yaml", SMALL_FEM, ("material.species.steel.density", "material.species.glass.density",
                                             "inlet.concentration.values.alumina")),
}


def _profiles(case, requests):
    sol = solve_case(case, "fem", log=quiet, comm=MPI.COMM_SELF)
    return np.array([sol.profile(q, np.array([x]))[0] for q, x in requests])



def _central_difference(case, key, requests):
    """(o(p + e) - o(p - e)) / 2e at the requested stations, e = E_REL |p|: two independent solves."""
    p = params.value(case, key)
    e = E_REL * abs(p)
    return (_profiles(params.with_values(case, {key: p + e}), requests)
            - _profiles(params.with_values(case, {key: p - e}), requests)) / (2 * e)

@pytest.fixture(scope="module", params=list(SCENES))
def scene_result(request):
    path, sets, keys = SCENES[request.param]
    case = load_case(path, sets)
    res = sensitivity(case, keys, "forward", MPI.COMM_SELF, quiet)
    return request.param, case, keys, res


def _table(res, keys, requests):
    rows = {(r["quantity"], r["x"], r["parameter"]): r for r in res["rows"]}
    D = np.array([[rows[(q, x, k)]["derivative"] for k in keys] for q, x in requests])
    V = np.array([rows[(q, x, keys[0])]["value"] for q, x in requests])
    return V, D


@pytest.mark.slow
def test_derivatives_match_central_differences(scene_result, figures):
    """Every derivative against central differences of two independent solves, every quantity at every station.

    One CI-sized case per scene: coupled (c, r, a, theta, h0, U, f0, u_b), flow (mu_s, theta,
    h0, u_b), segregation (b, c; h and v_avg are exactly independent of them there), a ternary (a
    solved species' density, the reference's, an inlet fraction)."""
    scene, case, keys, res = scene_result
    requests = station_requests(case)
    values, D = _table(res, keys, requests)
    # the same solution: the parameters as DG0 fields (differentiable) against a plain solve's Constants
    plain = _profiles(case, requests)
    figures.roundoff("fields against Constants: max relative difference of the values",
                     np.max(np.abs(values - plain) / np.maximum(np.abs(plain), 1.0)))
    worst = {}
    for j, key in enumerate(keys):
        fd = _central_difference(case, key, requests)
        for q in params.quantities(case):
            sel = np.array([r[0] == q for r in requests])
            scale = np.max(np.abs(fd[sel]))
            if scene == "segregation" and q in ("h", "v_avg"):  # the prescribed flow: exactly independent
                assert scale == 0.0 and np.all(D[sel, j] == 0.0), (key, q)
                continue
            assert scale > 0.0, (key, q)
            worst[f"{key}:{q}"] = float(np.max(np.abs(D[sel, j] - fd[sel])) / scale)
    figures.below("max relative difference, derivative against central difference", max(worst.values()),
                  FD_AGREEMENT[scene])


def test_forward_and_adjoint_agree_to_round_off(figures):
    """Forward and adjoint derivatives agree (every tangent and adjoint solve to a relative residual of 1e-14)."""
    path, sets, keys = SCENES["coupled"]
    case = load_case(path, sets)
    fwd = sensitivity(case, keys, "forward", MPI.COMM_SELF, quiet)
    adj = sensitivity(case, keys, "adjoint", MPI.COMM_SELF, quiet)
    assert fwd["mode"] == "forward" and adj["mode"] == "adjoint"
    assert fwd["cost"]["derivatives"]["solves"] == len(keys)
    assert adj["cost"]["derivatives"]["transposed_solves"] == len(station_requests(case))
    requests = station_requests(case)
    _, Df = _table(fwd, keys, requests)
    _, Da = _table(adj, keys, requests)
    scale = np.max(np.abs(Df), axis=0)
    figures.below("max |forward - adjoint| / max |forward|", np.max(np.abs(Df - Da) / scale), FORWARD_ADJOINT)


def test_auto_mode_takes_fewer_solves():
    case = load_case("cases/flow.yaml", SMALL_FEM)
    few = sensitivity(case, ("material.mu_s",), "auto", MPI.COMM_SELF, quiet)
    many_keys = ("material.mu_s", "material.mu_m", "material.I0", "material.a", "material.solids_fraction",
                 "chute.theta_deg", "inlet.height", "inlet.velocity.mean", "base.slip_velocity")
    many = sensitivity(case, many_keys, "auto", MPI.COMM_SELF, quiet)
    assert few["mode"] == "forward" and few["cost"]["derivatives"]["solves"] == 1
    # flow: 2 quantities x 4 stations = 8 outputs < 9 parameters
    assert many["mode"] == "adjoint" and many["cost"]["derivatives"]["transposed_solves"] == 8


@pytest.mark.parametrize("path, sets, key, words", [
    ("cases/segregation.yaml", [], "chute.theta_deg", "prescribed flow"),
    ("cases/segregation.yaml", [], "inlet.height", "prescribed flow"),
    ("cases/flow.yaml", [], "material.c", "monodisperse"),
    ("cases/flow.yaml", [], "material.density_ratio", "monodisperse"),
    ("cases/coupled_table_inlet.yaml", [], "inlet.velocity.mean", "table"),
    ("cases/coupled_table_inlet.yaml", [], "inlet.height", "not differentiable in h0"),
    ("cases/default.yaml", [], "chute.length", "mesh"),
    ("cases/default.yaml", [], "numerics.nx", "numerical"),
    ("cases/default.yaml", [], "material.cc", "did you mean material.c"),
    ("cases/ternary.yaml", [], "inlet.concentration.values.glass", "the remainder"),
    ("cases/ternary.yaml", [], "material.species.iron.density", "no species 'iron'"),
    ("cases/ternary.yaml", [], "material.density_ratio", "lists its species"),
    ("cases/default.yaml", [], "material.species.H.density", "no species 'H'"),
])
def test_keys_that_do_not_apply_are_refused(path, sets, key, words):
    case = load_case(path, sets)
    with pytest.raises(InputError) as exc:
        params.check(case, key)
    assert key in str(exc.value) and words in str(exc.value)


def test_bounds_come_from_the_schema():
    assert params.bounds("material.c") == (0.0, np.inf, True, False)
    assert params.bounds("material.a") == (0.0, 10.0, False, True)
    assert params.bounds("chute.theta_deg") == (0.0, 90.0, True, True)
    assert params.bounds("inlet.concentration.value") == (0.0, 1.0, False, False)


def test_update_equals_a_fresh_solve():
    """The calibration's warm start: ChuteProblem.update (fields, Dirichlet data, Q) then Newton
    gives the solution a new problem of the new case gives."""
    from conftest import solve_fem

    from chutefem.case_model import build_model
    from chutefem.fem.diagnostics import Columns, heights

    keys = ("material.c", "inlet.velocity.mean", "base.slip_velocity", "inlet.height")
    case = load_case("cases/default.yaml", SMALL_FEM + ["base.slip_velocity=0.5"])
    nw, _ = solve_fem(case, parameters=keys)
    new = params.with_values(case, {"material.c": 2.0, "inlet.velocity.mean": 5.5, "base.slip_velocity": 0.7,
                                    "inlet.height": 24.0})
    nw.problem.update(build_model(new))
    _, reason = nw.solve(nw.x.copy())
    assert reason > 0
    cols = Columns(nw.problem).integrals(nw.x)
    h = heights(nw.problem, nw.x)
    nw.release()
    ref = solve_case(new, "fem", log=quiet, comm=MPI.COMM_SELF)
    np.testing.assert_allclose(h, ref.h, rtol=1e-9)
    np.testing.assert_allclose(cols["U"], ref.profiles.v_avg, rtol=1e-9)
    np.testing.assert_allclose(cols["q"], ref.profiles.q, rtol=1e-9)


def test_command_writes_csv_and_json(cli, tmp_path):
    import json

    out = tmp_path / "sens"
    proc = cli("sensitivity", "cases/default.yaml", "--wrt", "material.c", "--wrt", "material.density_ratio",
               "--wrt", "chute.theta_deg", "--set", "numerics.nx=30", "--set", "numerics.nxi=6",
               "--out", out)
    assert proc.returncode == 0, proc.stderr
    lines = (out / "sensitivity.csv").read_text().splitlines()
    assert lines[0] == "quantity,x,parameter,value,derivative"
    assert len(lines) == 1 + 5 * 4 * 3
    assert {line.split(",")[1] for line in lines[1:]} == {"100.0", "250.0", "500.0", "1000.0"}
    js = json.loads((out / "sensitivity.json").read_text())
    assert js["mode"] == "forward" and js["cost"]["derivatives"]["solves"] == 3
    assert js["units"]["chute.theta_deg"] == "per degree"
    bad = cli("sensitivity", "cases/segregation.yaml", "--wrt", "chute.theta_deg", "--out", tmp_path / "bad")
    assert bad.returncode == 2 and "chute.theta_deg" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad").exists()


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["model.transport=conservative", "numerics.species_scheme=galerkin",
                                     "numerics.degree=2"])
def test_other_discretisations_differentiate_exactly_too(variant, figures):
    """The derivatives go through the forms, whatever the species scheme, transport or degree: against central
    differences."""
    keys = ("material.c", "inlet.velocity.mean")
    case = load_case("cases/default.yaml", SMALL_FEM + [variant])
    res = sensitivity(case, keys, "forward", MPI.COMM_SELF, quiet)
    requests = station_requests(case)
    _, D = _table(res, keys, requests)
    worst = 0.0
    for j, key in enumerate(keys):
        fd = _central_difference(case, key, requests)
        for q in params.quantities(case):
            sel = np.array([r[0] == q for r in requests])
            worst = max(worst, float(np.max(np.abs(D[sel, j] - fd[sel])) / np.max(np.abs(fd[sel]))))
    figures.below("max relative difference, derivative against central difference", worst, FD_AGREEMENT[variant])
