"""Stiff / extreme cases, fast CI subset of benchmarks/stiff_matrix.py (< 90 s total).

Every case must either succeed honestly (exit 0, f in [0, 1], flux error at
round-off) or fail cleanly (exit 1 solver / 2 input, a one-paragraph message
with no traceback, and no output folder that looks finished). A case is not
required to converge: the test pins down how it ends, not that it is easy.
"""

import json

import pytest
from conftest import CASES, run_cli

FEM = ["--method", "fem", "--set", "numerics.nx=100", "--set", "numerics.nxi=20"]
FEM_COARSE = ["--method", "fem", "--set", "numerics.nx=50", "--set", "numerics.nxi=10"]
MARCH = ["--method", "marching", "--set", "numerics.nxi=40", "--set", "numerics.surface_grading=10"]

F_TOL = 1e-12  # round-off below 0 / above 1 (the marching r = 10 run reaches f_min = -5e-13)


def check_outcome(res, out):
    """Exit 0 with a sound result, or exit 1/2 with a clean one-paragraph failure."""
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    if res.returncode == 0:
        s = json.loads((out / "summary.json").read_text())
        assert s["converged"] is True
        assert s["flux_error"] <= 1e-10, s["flux_error"]
        if s.get("f_min") is not None:
            assert -F_TOL <= s["f_min"] <= s["f_max"] <= 1 + F_TOL, (s["f_min"], s["f_max"])
        return s
    assert res.returncode in (1, 2), (res.returncode, res.stderr)
    msg = res.stderr.strip()
    assert msg.startswith("error:"), msg
    assert "\n\n" not in msg and "internal error" not in msg, msg  # one paragraph, not a bug
    if res.returncode == 1:
        words = " ".join(msg.split())
        assert "stage '" in words and "largest residual" in words, words
    # nothing that looks finished: no target folder; a kept last state is marked unconverged
    assert not out.exists()
    failed = out.parent / f"{out.name}.FAILED"
    if failed.exists():
        assert json.loads((failed / "summary.json").read_text())["converged"] is False
    assert not any("partial" in p.name for p in out.parent.iterdir())
    return None


def run(case, tmp_path, method_args, *sets):
    out = tmp_path / "run"
    args = []
    for s in sets:
        args += ["--set", s]
    res = run_cli("run", case, *method_args, *args, "--out", out, "--force", timeout=120)
    return res, out


@pytest.mark.parametrize("method", ["fem", "marching"])
def test_density_ratio_10_coupled(tmp_path, method):
    res, out = run(CASES / "default.yaml", tmp_path, FEM_COARSE if method == "fem" else MARCH,
                   "material.density_ratio=10")
    s = check_outcome(res, out)
    if method == "marching":  # measured: marching reaches r = 10 (FEM continuation stalls near r = 5-10)
        assert s is not None


@pytest.mark.parametrize("theta", [20.36, 37.45])
@pytest.mark.parametrize("method", ["fem", "marching"])
def test_flow_scene_near_the_window_ends(tmp_path, theta, method):
    res, out = run(CASES / "flow.yaml", tmp_path, FEM if method == "fem" else MARCH, f"chute.theta_deg={theta}")
    s = check_outcome(res, out)
    if s is not None:
        assert s["h_outlet"] > 0


@pytest.mark.parametrize("f_t", [0.01, 0.99])
def test_inlet_fraction_near_pure(tmp_path, f_t):
    res, out = run(CASES / "default.yaml", tmp_path, FEM, f"inlet.concentration.value={f_t}")
    check_outcome(res, out)


@pytest.mark.parametrize("method", ["fem", "marching"])
def test_very_short_chute(tmp_path, method):
    extra = ["numerics.nx=10"] if method == "fem" else []
    res, out = run(CASES / "default.yaml", tmp_path, FEM if method == "fem" else MARCH, "chute.length=10", *extra)
    s = check_outcome(res, out)
    if s is not None:  # ten grains downstream the layer has barely changed
        assert abs(s["h_outlet"] / 25.0 - 1) < 0.05


def test_slip_at_the_mean_velocity_is_an_input_error(tmp_path):
    res, out = run(CASES / "default.yaml", tmp_path, MARCH, "base.slip_velocity=5")
    assert res.returncode == 2 and "slip_velocity" in res.stderr
    check_outcome(res, out)


def test_zero_pivot_in_continuation_is_a_named_solver_failure(tmp_path):
    res, out = run(CASES / "default.yaml", tmp_path,
                   ["--method", "fem", "--set", "numerics.nx=60", "--set", "numerics.nxi=12"],
                   "material.density_ratio=10", "numerics.surface_grading=10")
    check_outcome(res, out)
