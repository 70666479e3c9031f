"""Sweeps: grid expansion, validation of every point up front, resumability with --reuse, nothing
replaced without --force, failed points named with exit 1, no half-written points."""

import json

import pytest
import yaml
from conftest import CASES, mpiexec, run_cli

from chutefem.errors import InputError
from chutefem.runs.sweep import load_sweep


def _sweep(tmp_path, grid: dict):
    p = tmp_path / "s.yaml"
    spec = {"name": "tiny", "base": str(CASES / "flow.yaml"), "method": "fem", "grid": grid}
    p.write_text(yaml.safe_dump(spec, sort_keys=False))
    return p


def test_grid_is_the_product_and_validated(tmp_path):
    spec, base, _, points = load_sweep(CASES / "paper" / "theta29_rho_fT_grid.yaml")
    assert len(points) == 20
    assert points[0][0] == "theta_deg-29__density_ratio-1.1__value-0.1"
    res = run_cli("sweep", _sweep(tmp_path, {"chute.theta_deg": [25, 95]}), "--out", tmp_path / "o")
    assert res.returncode == 2 and "theta_deg-95" in res.stderr and "Traceback" not in res.stderr


def test_sweep_runs_and_resumes(tmp_path):
    s = _sweep(tmp_path, {"numerics.nx": [20], "numerics.nxi": [6], "chute.length": [200.0],
                          "chute.theta_deg": [26, 28]})
    out = tmp_path / "o"
    res = run_cli("sweep", s, "--out", out, "-j", "2")
    assert res.returncode == 0, res.stderr
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and "h_outlet" in rows[0]
    # a half-written point (a temporary folder) and a finished one: resume redoes only the missing
    first = out / "nx-20__nxi-6__length-200__theta_deg-26"
    mtime = (first / "summary.json").stat().st_mtime
    second = out / "nx-20__nxi-6__length-200__theta_deg-28"
    import shutil

    shutil.rmtree(second)
    (out / ".nx-20__nxi-6__length-200__theta_deg-28.partial-999").mkdir()
    res = run_cli("sweep", s, "--out", out)  # into an existing folder: refused, nothing touched
    assert res.returncode == 2 and "--reuse" in res.stderr and "1 of 2 points finished" in " ".join(res.stderr.split())
    assert not second.exists()
    res = run_cli("sweep", s, "--out", out, "--reuse")
    assert res.returncode == 0, res.stderr
    assert (first / "summary.json").stat().st_mtime == mtime
    assert json.loads((second / "summary.json").read_text())["converged"] is True


@pytest.mark.mpi
def test_sweep_under_mpiexec_spreads_points_over_ranks(tmp_path):
    import subprocess
    import sys

    s = _sweep(tmp_path, {"numerics.nx": [20], "numerics.nxi": [6], "chute.length": [200.0],
                          "chute.theta_deg": [26, 27, 28]})
    out = tmp_path / "o"
    cmd = [mpiexec(), "-n", "3", sys.executable, "-m", "chutefem.cli", "sweep", str(s), "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 4 and all(",ok," in r for r in rows[1:])


def _results(out):
    import csv

    with open(out / "results.csv") as fh:
        return {r["point"]: r for r in csv.DictReader(fh)}


def test_a_changed_base_case_is_recomputed_never_resumed(tmp_path):
    """The issue's scenario: the base case's theta_deg changes from 27 to 31 and the same sweep
    file runs again. Every point's folder holds a theta = 27 result: each is recomputed (the log
    names the change), results.csv reports theta = 31, and an unchanged rerun solves nothing."""
    base = tmp_path / "base.yaml"

    def write_base(theta):
        base.write_text(yaml.safe_dump({"name": "b", "scene": "flow", "chute": {"theta_deg": theta, "length": 200.0},
                                        "numerics": {"nxi": 6}}))

    write_base(27)
    s = tmp_path / "s.yaml"
    s.write_text(yaml.safe_dump({"name": "stale", "base": "base.yaml", "method": "marching",
                                 "grid": {"inlet.height": [20.0, 25.0]}}))
    out = tmp_path / "o"
    assert run_cli("sweep", s, "--out", out).returncode == 0
    at27 = _results(out)
    write_base(31)
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/summary.json")}
    res = run_cli("sweep", s, "--out", out, "--reuse")  # --reuse keeps only results of this very case
    assert res.returncode == 2 and "--force" in res.stderr
    assert "2 point(s) hold a result for another case" in " ".join(res.stderr.split())
    assert "chute.theta_deg 27.0 -> 31.0" in res.stderr
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/summary.json")} == stamps
    res = run_cli("sweep", s, "--out", out, "--reuse", "--force")
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("recomputed") == 2 and "chute.theta_deg 27.0 -> 31.0" in res.stdout
    at31 = _results(out)
    for name, row in at31.items():
        summary = json.loads((out / name / "summary.json").read_text())
        assert summary["case"]["chute"]["theta_deg"] == 31
        assert row["h_outlet"] == repr(summary["h_outlet"]) != at27[name]["h_outlet"]
    # the theta = 31 answer is the one a fresh sweep gives
    fresh = tmp_path / "fresh"
    assert run_cli("sweep", s, "--out", fresh).returncode == 0
    assert {n: r["h_outlet"] for n, r in _results(fresh).items()} == {n: r["h_outlet"] for n, r in at31.items()}
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/summary.json")}
    res = run_cli("sweep", s, "--out", out, "--reuse")
    assert res.returncode == 0 and "recomputed" not in res.stdout
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/summary.json")} == stamps


def test_a_changed_table_file_is_recomputed(tmp_path):
    """The resume key holds the content of the case's table files, not only their path."""
    table = tmp_path / "u.csv"
    table.write_text("y,u\n0,0\n25,10\n")
    base = {"name": "b", "scene": "flow", "chute": {"theta_deg": 29, "length": 200.0}, "numerics": {"nxi": 6},
            "inlet": {"velocity": {"profile": "table", "file": str(table)}}}
    s = tmp_path / "s.yaml"
    s.write_text(yaml.safe_dump({"name": "tab", "base": base, "method": "marching", "grid": {"chute.theta_deg": [29]}}))
    out = tmp_path / "o"
    assert run_cli("sweep", s, "--out", out).returncode == 0
    before = _results(out)["theta_deg-29"]["h_outlet"]
    table.write_text("y,u\n0,1\n25,9\n")  # same path, another inlet
    res = run_cli("sweep", s, "--out", out, "--reuse", "--force")
    assert res.returncode == 0 and "recomputed" in res.stdout and "an inlet table" in res.stdout
    assert _results(out)["theta_deg-29"]["h_outlet"] != before


def test_the_old_method_name_is_refused_with_the_new_one(tmp_path):
    s = tmp_path / "s.yaml"
    s.write_text(yaml.safe_dump({"name": "old", "base": str(CASES / "flow.yaml"), "method": "paper",
                                 "grid": {"chute.theta_deg": [29]}}))
    res = run_cli("sweep", s, "--out", tmp_path / "o")
    assert res.returncode == 2 and "baseline" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o").exists()


def test_sweep_name_defaults_to_the_file_stem_and_grid_values_are_checked(tmp_path):
    p = tmp_path / "theta_scan.yaml"
    p.write_text(f"base: {CASES / 'flow.yaml'}\nmethod: fem\ngrid:\n  chute.theta_deg: [25, 26]\n")
    spec, _, _, points = load_sweep(p)
    assert spec.name == "theta_scan" and len(points) == 2
    p.write_text(f"base: {CASES / 'flow.yaml'}\ngrid:\n  chute.length: [100, .inf]\n")
    res = run_cli("validate", p)
    assert res.returncode == 2 and "grid.chute.length[1] = .inf" in " ".join(res.stderr.split())
    bad = tmp_path / "no good.yaml"
    bad.write_text(f"base: {CASES / 'flow.yaml'}\ngrid:\n  chute.theta_deg: [25]\n")
    res = run_cli("validate", bad)
    assert res.returncode == 2 and "has no 'name:'" in " ".join(res.stderr.split())


def test_set_applies_to_every_point_and_stays_out_of_the_names(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(f"base: {CASES / 'default.yaml'}\nset: {{numerics.nxi: 30, numerics.surface_grading: 1.0}}\n"
                 "grid: {chute.theta_deg: [25.0, 29.0], numerics.nxi: [40]}\n")
    _, _, _, points = load_sweep(p)
    assert [name for name, _, _ in points] == ["theta_deg-25__nxi-40", "theta_deg-29__nxi-40"]
    # set under every point, the grid over set; the coupled scene's other defaults stay
    assert {(c.numerics.nxi, c.numerics.surface_grading, c.numerics.inlet_grading) for _, _, c in points} == {
        (40, 1.0, 10.0)}
    p.write_text(f"base: {CASES / 'default.yaml'}\nset: {{numerics.nxii: 30}}\ngrid: {{chute.theta_deg: [25.0]}}\n")
    with pytest.raises(InputError, match="nxii"):
        load_sweep(p)


def test_a_point_outside_the_flowing_window_fails_validate_and_the_sweep_before_any_solve(tmp_path):
    s = _sweep(tmp_path, {"numerics.nxi": [6], "chute.length": [200.0], "chute.theta_deg": [28, 50]})
    for cmd in (("validate", s), ("sweep", s, "--out", tmp_path / "o")):
        res = run_cli(*cmd)
        msg = " ".join(res.stderr.split())
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
        assert "1 of 2 points cannot be solved" in msg and "theta_deg-50: chute.theta_deg = 50 lies outside the " \
            "flowing window" in msg and "theta_deg-28" not in msg
    assert not (tmp_path / "o").exists()


def test_a_failed_point_is_named_and_the_sweep_exits_1(tmp_path):
    """One point whose Newton cannot converge (one iteration per 50 d step): the other is solved,
    results.csv has both, the command names the failed point and why, exit 1."""
    s = tmp_path / "s.yaml"
    s.write_text(yaml.safe_dump({"name": "fails", "base": str(CASES / "flow.yaml"), "method": "marching",
                                 "set": {"chute.length": 100.0, "numerics.nxi": 10, "numerics.newton_max_it": 1},
                                 "grid": {"numerics.dx": [None, 50.0]}}))
    out = tmp_path / "o"
    res = run_cli("sweep", s, "--out", out)
    msg = " ".join(res.stderr.split())
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stdout + res.stderr
    assert "1 of 2 sweep points failed: dx-50:" in msg and "Newton" in msg and "--reuse" in msg
    rows = _results(out)
    assert rows["dx-None"]["status"] == "ok" and rows["dx-50"]["status"] == "failed" and rows["dx-50"]["error"]


def test_a_case_file_given_to_sweep_and_a_sweep_file_given_to_run_say_which_command(tmp_path):
    res = run_cli("sweep", CASES / "flow.yaml", "--out", tmp_path / "o")
    assert res.returncode == 2 and "is a case file" in res.stderr and "chutefem run" in " ".join(res.stderr.split())
    s = _sweep(tmp_path, {"chute.theta_deg": [28]})
    res = run_cli("run", s, "--out", tmp_path / "r")
    msg = " ".join(res.stderr.split())
    assert res.returncode == 2 and "is a sweep file" in msg and f"chutefem sweep {s}" in msg
