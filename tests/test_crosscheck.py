"""The FEM's built-in cross-check (runs/crosscheck.py, issue 14 item 3): every coupled FEM run
reports its difference from the marching solution on the same cells across the layer."""

import json

import dolfinx_solver  # noqa: F401
import pytest
from conftest import CASES, run_cli

from chutefem.loading import load_case
from chutefem.runs import crosscheck
from chutefem.runs.difference import differences
from chutefem.runs.dispatch import quiet, solve

SMALL = ["numerics.nx=50", "numerics.nxi=20"]


def test_summary_holds_the_marching_difference_and_false_turns_it_off(tmp_path):
    out = tmp_path / "run"
    sets = [a for s in SMALL for a in ("--set", s)]
    res = run_cli("run", CASES / "default.yaml", "--method", "fem", *sets, "--out", out, "--force", timeout=300)
    assert res.returncode == 0, res.stderr
    d = json.loads((out / "summary.json").read_text())["marching_difference"]
    assert d["marching_nxi"] == 20 and d["resolution_class"] == crosscheck.CLASSES[-1].name
    assert d["within_bounds"] is True and d["warnings"] == []
    assert set(crosscheck.CHECKED) <= set(d["differences"]) and 0.0 < d["differences"]["h"] < 1e-2
    res = run_cli("run", CASES / "default.yaml", "--method", "fem", *sets, "--set", "numerics.cross_check=false",
                  "--out", out, "--force", timeout=300)
    assert res.returncode == 0, res.stderr
    assert "marching_difference" not in json.loads((out / "summary.json").read_text())


def test_the_record_is_compare_s_table_and_a_contradiction_warns():
    """The record's differences are compare's table of the same two solutions; against the marching
    solution of another case (r = 6 instead of 2) the bounds are exceeded and the run warns."""
    case = load_case(CASES / "default.yaml", SMALL)
    fem = solve(case, "fem", log=quiet)
    march = solve(case, "marching", log=quiet)  # nxi 20: the FEM's cells across the layer
    assert fem.stats["marching_difference"]["differences"] == pytest.approx(
        differences(fem, march, case.chute.length)[0], rel=1e-12)
    other = solve(load_case(CASES / "default.yaml", [*SMALL, "material.density_ratio=6"]), "marching", log=quiet)
    record, warnings = crosscheck.marching_difference(fem, other, reused=False)
    assert record["within_bounds"] is False
    assert len(warnings) == 1 and "differ by more than documented" in warnings[0]
