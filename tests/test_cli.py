"""The commands as a user runs them: outputs, exit codes, no overwrite."""

import json
import math

import pytest
from conftest import CASES, run_cli


def test_limit_theta29_r1_h_inf_matches_closed_form(tmp_path):
    out = tmp_path / "lim"
    res = run_cli("limit", "--set", "scene=flow", "--set", "chute.theta_deg=29", "--out", out)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    th = math.radians(29.0)
    mu_s, mu_m = math.tan(math.radians(20.16)), math.tan(math.radians(37.65))
    I = 0.434 * (math.tan(th) - mu_s) / (mu_m - math.tan(th))
    h_closed = (0.58 * 5 * 25 / (0.4 * 0.58 * I * math.sqrt(math.cos(th) * 0.58))) ** 0.4
    assert s["h_inf"] == pytest.approx(h_closed, rel=1e-12)  # measured: identical (the CLI rounds nothing)
    for key in ("I_star", "h_inf", "v_inf", "u_surface"):
        assert key in s
    assert (out / "profiles.csv").read_text().startswith("y,xi,u,P,gd")


def test_limit_binary_writes_dycom(tmp_path):
    out = tmp_path / "lim"
    res = run_cli("limit", CASES / "default.yaml", "--out", out)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["dycom_inf"] > 0 and 0 < s["f_base"] < 1
    assert "f" in (out / "profiles.csv").read_text().splitlines()[0].split(",")


@pytest.mark.parametrize("theta", [19, 38])
def test_limit_outside_window_fails_with_window_message(tmp_path, theta):
    res = run_cli("limit", CASES / "flow.yaml", "--set", f"chute.theta_deg={theta}", "--out", tmp_path / "x")
    assert res.returncode != 0
    assert "flowing window" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "x").exists()


def test_existing_output_is_not_overwritten_without_force(tmp_path):
    out = tmp_path / "lim"
    assert run_cli("limit", CASES / "flow.yaml", "--out", out).returncode == 0
    res = run_cli("limit", CASES / "flow.yaml", "--out", out)
    assert res.returncode == 2 and "--force" in res.stderr
    assert run_cli("limit", CASES / "flow.yaml", "--out", out, "--force").returncode == 0


def test_output_path_that_is_a_file(tmp_path):
    (tmp_path / "file").write_text("x")
    res = run_cli("limit", CASES / "flow.yaml", "--out", tmp_path / "file" / "sub")
    assert res.returncode == 2 and "is a file" in res.stderr


def test_unknown_method_is_an_input_error(tmp_path):
    res = run_cli("run", CASES / "flow.yaml", "--method", "magic", "--out", tmp_path / "x")
    assert res.returncode == 2 and "magic" in res.stderr and "Traceback" not in res.stderr


def test_method_paper_is_refused_with_a_hint(tmp_path):
    res = run_cli("run", CASES / "flow.yaml", "--method", "paper", "--out", tmp_path / "x")
    assert res.returncode == 2 and "--method baseline" in res.stderr and "Traceback" not in res.stderr
    assert len(" ".join(res.stderr.split())) < 200 and not (tmp_path / "x").exists()


def test_python_dash_m_and_version():
    import subprocess
    import sys

    import chutefem

    res = subprocess.run([sys.executable, "-m", "chutefem", "--version"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == f"chutefem {chutefem.__version__}"
    res = run_cli("--help")
    assert res.returncode == 0 and "validate" in res.stdout
