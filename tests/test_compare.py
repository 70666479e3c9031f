"""`chutefem compare` (issue #4): FEM and marching agree at CI resolution on one case of each
scene, in the issue's table (h and v_avg at x = 0.1 L .. L, max relative difference <= 1e-3;
Delta y_com, y_com and the u and f fields at the stations, max absolute difference, gated by
--tol-abs), and the command gates on both tolerances (exit 1 beyond either, with the table written).

The absolute gates are twice the differences measured at commit 8f16d34 at these resolutions (each
method's own error there is larger: docs/results/study_graded.md, marching nxi 50: Delta y_com
0.075 d, f 0.19), so a regression of either solver in the developing region fails here. The two
coupled cases leave h and v_avg free (in the segregation scene they are prescribed, so only the
species rows can fail there); the paper-transport ones run the FEM's box scheme, the conservative
one its logit-Galerkin form.
"""

import json

import pytest
from conftest import CASES, run_cli

GRADED = ["numerics.nxi=50", "numerics.surface_grading=10", "numerics.inlet_grading=10"]
# scene: (case, overrides, --tol-abs); measured max absolute differences in the comments
SCENES = {
    "flow": (CASES / "flow.yaml", [], 0.03),  # u 0.014
    "segregation": (CASES / "segregation.yaml", [], 0.13),  # Delta y_com 0.037 d, f 0.065
    # binary cases need cells graded towards the surface (docs/accuracy-and-cost.md)
    "coupled": (CASES / "default.yaml", GRADED, 0.1),  # Delta y_com 0.051 d, f 0.055 (at 0.1 L)
    "coupled_conservative": (CASES / "conservative.yaml", GRADED, 0.06),  # Delta y_com 0.019 d, f 0.032
}
TOL_REL = 1e-3  # h 5.9e-4 (coupled), 3.9e-4 (conservative), 2.9e-4 (flow), v_avg 1e-7 (segregation)


def _compare(tmp_path, case, overrides, *extra):
    args = ["compare", case]
    for o in overrides:
        args += ["--set", o]
    return run_cli(*args, *extra, cwd=tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("scene", list(SCENES))
def test_fem_and_marching_agree_at_ci_resolution(scene, tmp_path, record_property):
    case, overrides, tol_abs = SCENES[scene]
    res = _compare(tmp_path, case, overrides, "--tol-rel", TOL_REL, "--tol-abs", tol_abs)
    report = json.loads(next((tmp_path / "runs").glob("*/compare/compare.json")).read_text())
    record_property("differences", report["differences"])
    assert res.returncode == 0, (report["differences"], res.stdout[-3000:] + res.stderr[-2000:])
    d = report["differences"]
    assert d["h"] <= TOL_REL and d["v_avg"] <= TOL_REL, d
    assert report["tolerances"] == {"relative (h, v_avg)": TOL_REL, "absolute (ycom, dycom, fields)": tol_abs}
    assert set(report["differences_whole_chute"]) >= {"h_all_x", "v_avg_all_x"}
    stations = ("0.1L", "0.25L", "0.5L", "1L")
    gated = [f"u@{s}" for s in stations]
    if scene != "flow":
        gated += ["dycom", "ycom_H", "ycom_L"] + [f"f@{s}" for s in stations]
    assert set(gated) <= set(d), (gated, d)
    assert all(d[k] <= tol_abs for k in gated), d


def test_compare_exits_1_beyond_the_tolerance(tmp_path):
    case, overrides, _ = SCENES["flow"]
    res = _compare(tmp_path, case, overrides + ["numerics.nx=50", "numerics.nxi=10"], "--tol-rel", "1e-9")
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    assert "exceed the given tolerance" in (res.stdout + res.stderr)
    assert (tmp_path / "runs" / "flow_theta29" / "compare" / "compare.csv").is_file()


def test_compare_gates_delta_ycom_and_f_on_the_absolute_tolerance(tmp_path):
    """h and v_avg well within --tol-rel 1: only the absolute rows (Delta y_com, f) can exceed."""
    case, _, _ = SCENES["coupled"]
    small = ["chute.length=200", "numerics.nx=50", "numerics.nxi=10"]
    res = _compare(tmp_path, case, small, "--tol-rel", "1", "--tol-abs", "1e-6")
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    report = json.loads(next((tmp_path / "runs").glob("*/compare/compare.json")).read_text())
    d = report["differences"]
    assert d["h"] <= 1 and d["v_avg"] <= 1 and d["dycom"] > 1e-6 and not report["within_tolerance"], d


def test_compare_reuse_reads_only_runs_of_this_very_case(tmp_path):
    case, overrides, _ = SCENES["flow"]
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
