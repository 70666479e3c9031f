"""Runs that cannot succeed fail cleanly: exit code, one message, nothing that looks finished."""

import json
import os
import signal
import subprocess
import sys
import time

from conftest import CASES, ROOT, run_cli

TINY = ["--set", "numerics.nx=20", "--set", "numerics.nxi=5", "--set", "chute.length=200"]


def _no_partial(folder):
    return not any(p.name.startswith(".") and "partial" in p.name for p in folder.iterdir())


def test_run_writes_outputs_and_refuses_overwrite(tmp_path):
    out = tmp_path / "run"
    res = run_cli("run", CASES / "flow.yaml", *TINY, "--out", out)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is True and s["method"] == "fem"
    assert (out / "profiles.csv").read_text().splitlines()[0] == "x,h,v_avg,ycom_H,ycom_L,dycom,q,q_H"
    res = run_cli("run", CASES / "flow.yaml", *TINY, "--out", out)
    assert res.returncode == 2 and "--force" in res.stderr and "Traceback" not in res.stderr


def test_unwritable_output_fails_before_solving(tmp_path):
    res = run_cli("run", CASES / "flow.yaml", *TINY, "--out", "/proc/chutefem_cannot_write")
    assert res.returncode == 2 and "cannot write" in res.stderr
    assert "newton" not in res.stdout  # refused before any work


def test_newton_failure_names_the_stage_and_keeps_state_aside(tmp_path):
    out = tmp_path / "run"
    res = run_cli("run", CASES / "default.yaml", *TINY, "--set", "numerics.newton_max_it=2", "--out", out)
    assert res.returncode == 1
    msg = " ".join(res.stderr.split())
    for words in ("Newton did not converge", "at stage '", "largest residual", "FAILED"):
        assert words in msg
    # two iterations per stage from a good start: still converging, so the advice is the budget
    assert "still converging" in msg and "numerics.newton_max_it = 2" in msg
    assert "Traceback" not in res.stderr
    assert not out.exists()
    failed = tmp_path / "run.FAILED"
    assert json.loads((failed / "summary.json").read_text())["converged"] is False
    assert _no_partial(tmp_path)


def test_ctrl_c_mid_solve_leaves_nothing_that_looks_finished(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "chutefem.cli", "run", str(CASES / "default.yaml"), "--set", "numerics.nx=500",
           "--set", "numerics.nxi=50", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    for line in proc.stdout:  # wait until Newton is running
        if "newton" in line or time.time() > deadline:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "interrupted" in err and "Traceback" not in err
    assert not out.exists() and _no_partial(tmp_path)


def test_failure_advice_follows_what_the_failure_looked_like():
    import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)

    from chutefem.fem.strategy import failure_advice

    still = {"residuals": [1e2, 1.0, 1e-3]}    # quadratic to the end: out of budget
    stall = {"residuals": [1e2, 90.0, 89.0]}   # a stall
    assert "numerics.newton_max_it = 7" in failure_advice(7, still, -5, steady_found=True)
    assert "--method marching" in failure_advice(7, stall, -5, steady_found=True)
    assert "--method marching" in failure_advice(7, still, -4, steady_found=True)  # NaN is no budget problem
    no_state = failure_advice(7, stall, -6, steady_found=False)
    assert "steady flowing state" in no_state and "--method marching" not in no_state


def test_an_inlet_profile_the_mesh_does_not_resolve_is_named(tmp_path):
    """A near-plug inlet (1 d sheared base layer) on 5 graded cells across 25 d (numerics.resolve_inlet
    off): the FEM's discrete inlet column carries ~8 % less flux than the profile. The run is
    consistent, but it is a different inlet, and the user must be told (stdout and summary.json).
    With the cells moved to the profile's bend (the default) the same 5 cells carry it to ~1e-4."""
    table = tmp_path / "plug.csv"
    table.write_text("y,u\n0,0\n0.25,1.25\n0.5,2.5\n0.75,3.75\n1,5\n2,5\n25,5\n")
    plug = ["--set", "inlet.velocity.profile=table", "--set", f"inlet.velocity.file={table}",
            "--set", "inlet.velocity.mean=null"]
    out = tmp_path / "run"
    res = run_cli("run", CASES / "flow.yaml", *TINY, *plug, "--set", "numerics.resolve_inlet=false", "--out", out)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["mesh"]["xi_cells"] == "graded"
    assert s["inlet_flux_representation_error"] < -0.05
    assert len(s["warnings"]) == 1 and "below the inlet profile" in s["warnings"][0]
    assert "warning: the mesh's inlet column" in res.stdout
    res = run_cli("run", CASES / "flow.yaml", *TINY, *plug, "--out", tmp_path / "adapted")
    assert res.returncode == 0, res.stderr
    s = json.loads((tmp_path / "adapted" / "summary.json").read_text())
    assert s["mesh"]["xi_cells"] == "adapted to the inlet profile"
    assert abs(s["inlet_flux_representation_error"]) < 2e-4 and s["warnings"] == []
    # a resolved (linear) inlet: no warning
    res = run_cli("run", CASES / "flow.yaml", *TINY, "--out", tmp_path / "linear")
    assert res.returncode == 0 and json.loads((tmp_path / "linear" / "summary.json").read_text())["warnings"] == []
