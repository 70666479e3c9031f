"""Every shipped case runs, with both methods, at a coarse resolution (the dolfinx demo-test
pattern: what a user would run first must not be the one thing CI never runs).

Each ``cases/*.yaml`` goes through ``chutefem run`` as a subprocess with ``--set`` coarse
numerics; the run must converge with sane results (finite, f in [0, 1], the imposed flux
conserved) and the two discretisations must agree at the outlet to the accuracy of the
coarse grids. ``cases/paper/`` holds sweep files (tests/test_sweep.py).
"""

import json
import math

import pytest
from conftest import CASES, run_cli

CASE_FILES = sorted(CASES.glob("*.yaml"))
COARSE = {"fem": ["--set", "numerics.nx=25", "--set", "numerics.nxi=8"],
          "marching": ["--set", "numerics.nxi=8"]}
# FEM 25 x 8 against marching nxi 8 on the shipped chutes: measured outlet differences 0.25 %
# (flow) to 2.2 % (h, the tabulated inlet); 0 and 2e-6 in the segregation scenes (prescribed h)
AGREE_REL = 0.05
# cases whose coarse run needs more cells across the layer: the ternary's steel (r = 3.1) packs a
# surface layer that 8 cells do not resolve (h differs by 6.3 % there, as a binary of r = 3.1 by 8.3 %;
# 1.3 % on 16 cells)
FINER = {"ternary": ["--set", "numerics.nxi=16"]}


@pytest.fixture(scope="module")
def coarse_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("cases")
    done = {}

    def run(name, method):
        if (name, method) not in done:
            out = root / name / method
            res = run_cli("run", CASES / f"{name}.yaml", "--method", method, *COARSE[method], *FINER.get(name, []),
                          "--out", out, timeout=900)
            assert res.returncode == 0, res.stderr[-2000:]
            done[name, method] = json.loads((out / "summary.json").read_text())
        return done[name, method]

    return run


@pytest.mark.parametrize("method", ["fem", "marching"])
@pytest.mark.parametrize("name", [p.stem for p in CASE_FILES])
def test_shipped_case_runs(coarse_runs, name, method):
    s = coarse_runs(name, method)
    assert s["converged"] and s["method"] == method and s["case"]["name"]
    for key in ("h_outlet", "v_avg_outlet"):
        assert math.isfinite(s[key]) and s[key] > 0, key
    if s["scene"] != "flow":
        assert -1e-6 <= s["f_min"] and s["f_max"] <= 1 + 1e-6
        assert math.isfinite(s["dycom_outlet"])
    # the flux each method imposes is conserved (the FEM's segregation scene: a Galerkin error in x,
    # measured 3.6e-7 and 1.2e-6 on 25 x 8)
    assert s["flux_error"] < (1e-5 if (method, s["scene"]) == ("fem", "segregation") else 1e-8)


@pytest.mark.parametrize("name", [p.stem for p in CASE_FILES])
def test_shipped_case_methods_agree(coarse_runs, name):
    fem, march = coarse_runs(name, "fem"), coarse_runs(name, "marching")
    for key in ("h_outlet", "v_avg_outlet"):
        assert abs(fem[key] / march[key] - 1) < AGREE_REL, (key, fem[key], march[key])
