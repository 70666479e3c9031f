"""Convergence studies: ladder, table, observed orders, plots, resumability."""

import csv
import json

from conftest import CASES, run_cli

from chutefem.loading import load_case
from chutefem.runs.study import Richardson, StudySpec, build_ladder, error_keys, observed_order, reference_level


def test_default_ladder_and_reference():
    case = load_case(CASES / "default.yaml")
    spec = StudySpec(methods=["fem", "fem-p2", "marching", "marching-dx"])
    ladder = build_ladder(case, spec)
    labels = {s: [lv.label for lv in ladder if lv.series == s] for s in ("fem", "fem-p2", "marching")}
    assert labels["fem"] == ["62x25", "125x50", "250x100"]  # the coupled scene's 125 x 50 at level 1
    assert labels["fem-p2"] == ["31x12", "62x25", "125x50"]  # same unknowns as the degree-1 ladder
    assert labels["marching"] == ["nxi50", "nxi100", "nxi200", "nxi400"]
    march = [lv for lv in ladder if lv.series == "marching"]
    assert [lv.overrides["rtol"] for lv in march] == [1e-6, 2.5e-7, 6.25e-8, 1.5625e-8]
    assert all(lv.overrides["surface_grading"] == 10.0 for lv in march)  # the case's own grading
    uniform = load_case(CASES / "default.yaml", ["numerics.surface_grading=1"])
    assert all(lv.overrides["surface_grading"] == 30.0  # binary on uniform cells: graded 30
               for lv in build_ladder(uniform, spec) if lv.series == "marching")
    dxs = [lv.overrides["dx"] for lv in ladder if lv.series == "marching-dx"]
    assert dxs == [2.5, 1.25, 0.625, 0.3125]  # h0/10, halved
    ref = reference_level(case, ladder, spec)
    assert ref.overrides["nxi"] == 1600 and ref.overrides["rtol"] < march[-1].overrides["rtol"]
    assert "f" in error_keys("coupled") and "f" not in error_keys("flow") and "L_seg" not in error_keys("flow")


def test_observed_order_and_richardson_weights():
    assert abs(observed_order(4e-3, 1e-3, 10, 20) - 2.0) < 1e-12
    assert observed_order(None, 1e-3, 10, 20) is None and observed_order(0.0, 1e-3, 10, 20) is None

    class Fake:
        def __init__(self, v):
            self.v = v

        def scalar(self, key):
            return self.v

    # q(n) = q* + C n^-2: the extrapolation of n = 10, 20 is q* exactly
    r = Richardson(Fake(1.0 + 5 / 400), Fake(1.0 + 5 / 100), p=2.0, ratio=2.0)
    assert abs(r.scalar("x") - 1.0) < 1e-14


def test_study_marching_flow_converges_and_resumes(tmp_path):
    out = tmp_path / "study"
    args = ["study", CASES / "flow.yaml", "--set", "chute.length=200", "--methods", "marching",
            "--marching-coarse", "8", "--levels", "3", "--out", out]
    res = run_cli(*args)
    assert res.returncode == 0, res.stderr + res.stdout
    assert "observed orders" in res.stdout and "marching nxi 128" in res.stdout
    with open(out / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    cols = rows[0].keys()
    for c in ("series", "method", "label", "unknowns", "newton_iterations", "wall_time_s", "peak_memory_mb",
              "reference", "err_h", "err_v_avg", "err_u", "err_u_L1", "err_u@0.1L", "err_u@1L", "order_h",
              "order_v_avg"):
        assert c in cols, c
    assert "err_f" not in cols and "err_dycom" not in cols  # a flow scene has neither
    assert [r["label"] for r in rows] == ["nxi8", "nxi16", "nxi32"]
    assert all(r["status"] == "ok" and float(r["wall_time_s"]) > 0 and float(r["peak_memory_mb"]) > 10
               for r in rows)
    for q in ("h", "v_avg", "u"):
        e = [float(r[f"err_{q}"]) for r in rows]
        assert e[0] > e[1] > e[2] > 0, (q, e)
    orders = [float(r["order_h"]) for r in rows[1:]]
    assert rows[0]["order_h"] == "" and all(1.7 < o < 2.6 for o in orders), orders  # second order in nxi
    report = json.loads((out / "study.json").read_text())
    assert report["reference"]["kind"] == "marching" and report["reference"]["numerics"]["nxi"] == 128
    est = report["reference"]["error_estimate"]["h"]  # the reference's own error, well below the levels'
    assert 0 < est < float(rows[-1]["err_h"]) / 10
    assert len(report["orders"]["marching"]["h"]) == 2
    for png in ("work_precision.png", "error_vs_resolution.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"

    # the same command again is refused (its folder exists); with --reuse it reuses every finished
    # level (and the reference): nothing is solved
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/*/summary.json")}
    assert len(stamps) == 4
    res = run_cli(*args)
    assert res.returncode == 2 and "4 of 4 levels finished" in " ".join(res.stderr.split()), res.stderr
    res = run_cli(*args, "--reuse")
    assert res.returncode == 0, res.stderr
    assert "4 of 4 runs already finished" in res.stdout
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/*/summary.json")} == stamps
    with open(out / "study.csv") as fh:
        assert [r["err_h"] for r in csv.DictReader(fh)] == [r["err_h"] for r in rows]

    # another reference on the same levels: still no solve
    res = run_cli(*args, "--reference", "richardson", "--reuse")
    assert res.returncode == 0, res.stderr
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/*/summary.json")} == stamps
    with open(out / "study.csv") as fh:
        rich = list(csv.DictReader(fh))
    assert rich[0]["reference"] == "richardson" and float(rich[0]["err_h"]) > float(rich[1]["err_h"])
