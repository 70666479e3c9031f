"""`chutefem compare`: FEM and marching agree at CI resolution on one case of each scene, and the
command gates on both tolerances (exit 1 beyond either, with the table written).

Per scene the table (h and v_avg at x = 0.1 L .. L, max relative difference; Delta y_com, y_com
and the u and f fields at the stations, max absolute difference) is pinned: each row is the
difference of two discretisations of one model, a deterministic discretisation figure. The
gates --tol-rel and --tol-abs passed to the command lie within 1.5x of the largest row each
gates (each method's own error at these resolutions is larger: docs/accuracy-and-cost.md), so
a regression of either solver in the developing region fails here twice. The two coupled cases
leave h and v_avg free (in the segregation scene they are prescribed, so only the species rows
can fail there); both run the box schemes, the conservative one its own.
"""

import json
import shutil

import pytest
from conftest import CASES, FEM_50x10, cli_sets, run_cli

GRADED = ["numerics.nxi=50", "numerics.surface_grading=10", "numerics.inlet_grading=10"]
STATIONS = ("0.1L", "0.25L", "0.5L", "1L")
# scene: (case, overrides, --tol-rel, --tol-abs), the gates 1.5x the largest difference measured of each kind
SCENES = {
    "flow": (CASES / "flow.yaml", [], 4.4e-4, 0.02),  # h 2.94e-4; u 0.0139
    "segregation": (CASES / "segregation.yaml", [], 1.5e-7, 0.095),  # v_avg 1.0e-7 (prescribed); f 0.0649
    # binary cases need cells graded towards the surface (docs/accuracy-and-cost.md)
    "coupled": (CASES / "default.yaml", GRADED, 8.5e-4, 0.08),  # h 5.82e-4; Delta y_com 0.0552
    "coupled_conservative": (CASES / "conservative.yaml", GRADED, 7e-4, 0.054),  # h 4.72e-4; Delta y_com 0.0363
}


def _compare(tmp_path, case, overrides, *extra):
    args = ["compare", case]
    for o in overrides:
        args += ["--set", o]
    return run_cli(*args, *extra, cwd=tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("scene", list(SCENES))
def test_fem_and_marching_agree_at_ci_resolution(scene, tmp_path, figures):
    """`chutefem compare` at CI resolution, max over the stations 0.1 L .. L: every row pinned, the gates within
    1.5x."""
    case, overrides, tol_rel, tol_abs = SCENES[scene]
    res = _compare(tmp_path, case, overrides, "--tol-rel", tol_rel, "--tol-abs", tol_abs)
    report = json.loads(next((tmp_path / "runs").glob("*/compare*/compare.json")).read_text())
    d = report["differences"]
    assert res.returncode == 0, (d, res.stdout[-3000:] + res.stderr[-2000:])
    assert report["tolerances"] == {"relative (h, v_avg)": tol_rel, "absolute (ycom, dycom, fields)": tol_abs}
    assert set(report["differences_whole_chute"]) >= {"h_all_x", "v_avg_all_x"}
    figures.pin("h, v_avg (relative)", [d["h"], d["v_avg"]])
    figures.below("largest relative row: the gate --tol-rel", max(d["h"], d["v_avg"]), tol_rel)
    figures.pin("u at the stations", [d[f"u@{s}"] for s in STATIONS])
    gated = [f"u@{s}" for s in STATIONS]
    if scene != "flow":
        figures.pin("y_com,H, y_com,L, Delta y_com [d]", [d["ycom_H"], d["ycom_L"], d["dycom"]])
        figures.pin("f at the stations", [d[f"f@{s}"] for s in STATIONS])
        gated += ["dycom", "ycom_H", "ycom_L"] + [f"f@{s}" for s in STATIONS]
    figures.below("largest absolute row: the gate --tol-abs", max(d[k] for k in gated), tol_abs)


def test_compare_exits_1_beyond_the_tolerance(tmp_path):
    case, overrides, _, _ = SCENES["flow"]
    res = _compare(tmp_path, case, overrides + FEM_50x10, "--tol-rel", "1e-9")
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    assert "exceed the given tolerance in h, v_avg" in " ".join(res.stderr.split())
    table = next((tmp_path / "runs" / "flow_theta29").glob("compare__*/compare.csv")).read_text().splitlines()
    assert table[0] == "quantity,kind,difference,tolerance,status"
    assert table[1].startswith("h,max relative,") and table[1].endswith(",1e-09,FAIL")
    assert [r for r in res.stdout.splitlines() if r.split()[:1] == ["h"]][0].endswith("FAIL  <--")
    assert any(r.startswith("u@0.1L,") and r.endswith(",,not gated") for r in table)  # no --tol-abs


def test_compare_gates_delta_ycom_and_f_on_the_absolute_tolerance(tmp_path):
    """h and v_avg well within --tol-rel 1: only the absolute rows (Delta y_com, f) can exceed."""
    case, _, _, _ = SCENES["coupled"]
    small = ["chute.length=200", *FEM_50x10]
    res = _compare(tmp_path, case, small, "--tol-rel", "1", "--tol-abs", "1e-6")
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    report = json.loads(next((tmp_path / "runs").glob("*/compare*/compare.json")).read_text())
    d = report["differences"]
    assert d["h"] <= 1 and d["v_avg"] <= 1 and d["dycom"] > 1e-6 and report["within_tolerance"] is False, d
    assert "dycom" in report["failed"] and "h" not in report["failed"]
    assert (next((tmp_path / "runs").glob("*/compare*/compare.png"))).read_bytes()[:4] == b"\x89PNG"


def test_compare_never_touches_the_runs_of_chutefem_run_and_reuses_only_this_very_case(tmp_path):
    """The issue's scenario: `chutefem run` (FEM and marching), then `chutefem compare`: the runs and
    a figure in them stay as they were; compare solves into its own folder, and with --reuse reads
    the runs of this very case instead of solving. Into an existing compare folder it needs --reuse
    or --force; a run there holding another case (the case file edited) is replaced only with
    --force. Without a tolerance it checks nothing and says so."""
    case = tmp_path / "flow.yaml"
    case.write_text((CASES / "flow.yaml").read_text())
    small = cli_sets(FEM_50x10)
    for method in ("fem", "marching"):
        assert run_cli("run", case, *small, "--method", method, cwd=tmp_path).returncode == 0
    runs = tmp_path / "runs" / "flow_theta29"
    (fem_run,) = runs.glob("fem__*")
    (fem_run / "overview.png").write_bytes(b"a figure of the user's")

    def stamps(folder):
        return {p: (p.stat().st_mtime_ns, p.stat().st_size) for p in folder.rglob("*") if p.is_file()}

    before = {m: stamps(next(runs.glob(f"{m}__*"))) for m in ("fem", "marching")}
    res = run_cli("compare", case, *small, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "no tolerance given" in res.stdout and "FAIL" not in res.stdout
    (target,) = runs.glob("compare__*")
    report = json.loads((target / "compare.json").read_text())
    assert report["within_tolerance"] is None and report["runs"]["fem"] == str(target.relative_to(tmp_path) / "fem")
    assert {m: stamps(next(runs.glob(f"{m}__*"))) for m in ("fem", "marching")} == before

    res = run_cli("compare", case, *small, cwd=tmp_path)  # its folder exists: refused
    assert res.returncode == 2 and "--reuse" in res.stderr and "--force" in res.stderr
    shutil.rmtree(target)
    res = run_cli("compare", case, *small, "--reuse", cwd=tmp_path)  # the runs of `chutefem run`, read only
    assert res.returncode == 0 and "newton" not in res.stdout and res.stdout.count("reusing") == 2
    assert not (target / "fem").exists() and (target / "compare.json").is_file()
    assert {m: stamps(next(runs.glob(f"{m}__*"))) for m in ("fem", "marching")} == before

    case.write_text(case.read_text().replace("theta_deg: 29", "theta_deg: 28"))  # the same name, another case
    assert "theta_deg: 28" in case.read_text()
    shutil.rmtree(target)
    assert run_cli("compare", case, *small, cwd=tmp_path).returncode == 0  # solves into its own folder
    case.write_text(case.read_text().replace("theta_deg: 28", "theta_deg: 27"))
    res = run_cli("compare", case, *small, "--reuse", cwd=tmp_path)
    msg = " ".join(res.stderr.split())
    assert res.returncode == 2 and "2 run(s) hold a result for another case" in msg
    assert "chute.theta_deg 28.0 -> 27.0" in msg
    res = run_cli("compare", case, *small, "--reuse", "--force", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads((target / "fem" / "summary.json").read_text())["case"]["chute"]["theta_deg"] == 27.0
    assert {m: stamps(next(runs.glob(f"{m}__*"))) for m in ("fem", "marching")} == before
