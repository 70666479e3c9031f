"""The FEM's built-in cross-check (runs/crosscheck.py): every coupled FEM run reports its difference
from the marching solution on the same cells across the layer, and warns beyond its resolution
class's documented bounds.

The bounds are held against the table docs/stiff-cases.md states (not against the code's own
table); the record's differences against the solutions' profiles computed here, without
difference.py; a contradiction warns. The paper class runs once in the suite, on the default
case (tests/test_fem_limits.py: test_the_default_case_is_in_the_paper_class_and_within_its_bounds).
"""

import json
import re

import dolfinx_solver  # noqa: F401
import numpy as np
import pytest
from conftest import CASES, ROOT, run_cli

from chutefem.case_model import build_model
from chutefem.loading import load_case
from chutefem.marching.solve import solve as solve_marching
from chutefem.runs import crosscheck
from chutefem.runs.dispatch import START_MAX_STEP, START_RTOL, quiet, solve

SMALL = ["numerics.nx=50", "numerics.nxi=20"]
STATIONS = np.array([0.1, 0.25, 0.5, 1.0])


def documented_bounds() -> dict[str, tuple[int, float, float, float]]:
    """The bounds table of docs/stiff-cases.md: class -> (min nxi, min surface grading, relative, Delta y_com)."""
    text = (ROOT / "docs" / "stiff-cases.md").read_text()
    row = r"^\| \*\*(\w+)\*\* \| nξ ≥ (\d+)(?:, surface_grading ≥ ([\d.]+))? \| ([\d.e-]+) \| ([\d.]+) d \|$"
    rows = re.findall(row, text, re.M)
    return {name: (int(nxi), float(g or 1.0), float(rel), float(dy)) for name, nxi, g, rel, dy in rows}


def test_the_classes_are_the_documented_ones():
    """runs/crosscheck.CLASSES against the bounds table docs/stiff-cases.md states, class by class."""
    documented = documented_bounds()
    assert [c.name.split(" ")[0] for c in crosscheck.CLASSES] == list(documented) == ["paper", "CI"]
    for cls in crosscheck.CLASSES:
        nxi, grading, rel, dycom = documented[cls.name.split(" ")[0]]
        assert (cls.min_nxi, cls.min_grading, cls.relative, cls.dycom) == (nxi, grading, rel, dycom), cls


def test_summary_holds_the_marching_difference_and_false_turns_it_off(tmp_path, figures):
    """A CI-class run (50 x 20): summary.json holds the cross-check's record, within the class's bounds.

    numerics.cross_check false removes it."""
    out = tmp_path / "run"
    sets = [a for s in SMALL for a in ("--set", s)]
    res = run_cli("run", CASES / "default.yaml", "--method", "fem", *sets, "--out", out, "--force", timeout=300)
    assert res.returncode == 0, res.stderr
    d = json.loads((out / "summary.json").read_text())["marching_difference"]
    assert d["marching_nxi"] == 20 and d["resolution_class"] == "CI (nxi >= 20)"
    assert d["within_bounds"] is True and d["warnings"] == []
    assert d["bounds"] == {"h": 3e-2, "v_avg": 3e-2, "dycom": 1.2}
    figures.pin("FEM - marching: h, v_avg (relative), Delta y_com [d]",
                [d["differences"][k] for k in crosscheck.CHECKED])
    res = run_cli("run", CASES / "default.yaml", "--method", "fem", *sets, "--set", "numerics.cross_check=false",
                  "--out", out, "--force", timeout=300)
    assert res.returncode == 0, res.stderr
    assert "marching_difference" not in json.loads((out / "summary.json").read_text())


def _at_stations(sol, key, length):
    """Profile ``key`` of a Solution at the stations, from its own arrays (not Solution.profile)."""
    return np.interp(STATIONS * length, sol.profiles.x, getattr(sol.profiles, key))


def test_the_record_is_the_stations_difference_and_a_contradiction_warns():
    """The record's h, v_avg and Delta y_com rows against the two solutions' profiles at the stations,
    computed here, the marching one marched with the FEM start's step control, which the record names.

    Against the marching solution of another case (r = 6 instead of 2) the bounds are exceeded
    and the run warns."""
    case = load_case(CASES / "default.yaml", SMALL)
    fem = solve(case, "fem", log=quiet)
    # nxi 20: the FEM's cells across the layer; the start's loose steps
    march = solve_marching(case, build_model(case), quiet, rtol=START_RTOL, dx_max=START_MAX_STEP * case.chute.length)
    full = fem.stats["marching_difference"]
    assert full["marching_step_control"] == f"adaptive, rtol {START_RTOL:g}"
    assert full["marching_steps"] == march.stats["mesh"]["steps"]
    record = full["differences"]
    L = case.chute.length
    for key in ("h", "v_avg"):
        a, b = _at_stations(fem, key, L), _at_stations(march, key, L)
        assert record[key] == pytest.approx(np.max(np.abs(a - b) / np.abs(b)), rel=1e-12), key
    dy = np.max(np.abs(_at_stations(fem, "ycom_L", L) - _at_stations(fem, "ycom_H", L)
                       - _at_stations(march, "ycom_L", L) + _at_stations(march, "ycom_H", L)))
    assert record["dycom"] == pytest.approx(dy, rel=1e-12)
    other = solve(load_case(CASES / "default.yaml", [*SMALL, "material.density_ratio=6"]), "marching", log=quiet)
    rec, warnings = crosscheck.marching_difference(fem, other, reused=False)
    assert rec["within_bounds"] is False
    assert len(warnings) == 1 and "differ by more than documented" in warnings[0]
