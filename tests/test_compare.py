"""`chutefem compare` (issue #4): FEM and marching agree at CI resolution on one case of each
scene, in the issue's table (h and v_avg at x = 0.1 L .. L, max relative difference <= 1e-3),
and the command gates on its tolerance (exit 1 beyond it, with the table written)."""

import json

import pytest
from conftest import CASES, run_cli

SCENES = {
    "flow": (CASES / "flow.yaml", []),
    "segregation": (CASES / "segregation.yaml", []),
    # binary cases need cells graded towards the surface (docs/accuracy-and-cost.md)
    "coupled": (CASES / "default.yaml", ["numerics.nxi=50", "numerics.surface_grading=10",
                                         "numerics.inlet_grading=10"]),
}


def _compare(tmp_path, case, overrides, *extra):
    args = ["compare", case]
    for o in overrides:
        args += ["--set", o]
    return run_cli(*args, *extra, cwd=tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("scene", list(SCENES))
def test_fem_and_marching_agree_at_ci_resolution(scene, tmp_path, record_property):
    case, overrides = SCENES[scene]
    res = _compare(tmp_path, case, overrides, "--tol-rel", "1e-3")
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    report = json.loads(next((tmp_path / "runs").glob("*/compare/compare.json")).read_text())
    record_property("differences", report["differences"])
    d = report["differences"]
    assert d["h"] <= 1e-3 and d["v_avg"] <= 1e-3, d
    assert set(report["differences_whole_chute"]) >= {"h_all_x", "v_avg_all_x"}
    if scene != "flow":
        assert {"dycom", "f@1L"} <= set(d)


def test_compare_exits_1_beyond_the_tolerance(tmp_path):
    case, overrides = SCENES["flow"]
    res = _compare(tmp_path, case, overrides + ["numerics.nx=50", "numerics.nxi=10"], "--tol-rel", "1e-9")
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    assert "exceed the given tolerance" in (res.stdout + res.stderr)
    assert (tmp_path / "runs" / "flow_theta29" / "compare" / "compare.csv").is_file()


def test_compare_reuse_reads_only_runs_of_this_very_case(tmp_path):
    case, overrides = SCENES["flow"]
    small = overrides + ["numerics.nx=50", "numerics.nxi=10"]
    assert _compare(tmp_path, case, small).returncode == 0
    runs = tmp_path / "runs" / "flow_theta29"

    def stamps():
        return {m: (runs / m / "summary.json").stat().st_mtime_ns for m in ("fem", "marching")}

    before = stamps()
    res = _compare(tmp_path, case, small, "--reuse")
    assert res.returncode == 0 and "newton" not in res.stdout and stamps() == before  # nothing solved
    res = _compare(tmp_path, case, small + ["chute.theta_deg=28"], "--reuse")
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("holds another case") == 2 and "chute.theta_deg 29.0 -> 28.0" in res.stdout
    assert json.loads((runs / "fem" / "summary.json").read_text())["case"]["chute"]["theta_deg"] == 28.0
