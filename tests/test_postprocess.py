"""Post-processing: a colour-map figure from a tiny run (fast: one small FEM solve)."""

import json
import shutil
import sys

import numpy as np
import pytest
from conftest import ROOT, SMALL_RUN, cli_sets, run_cli

sys.path.insert(0, str(ROOT / "postprocess"))

import make_figures


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny") / "run"
    res = run_cli("run", ROOT / "cases" / "default.yaml", "--out", out, *cli_sets(SMALL_RUN), timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    return out


def _is_png(path):
    return path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_plot_command_colour_map(tiny_run, tmp_path):
    res = run_cli("plot", tiny_run, "--out", tmp_path / "overview.png")
    assert res.returncode == 0, res.stderr
    assert _is_png(tmp_path / "overview.png")


def test_make_figures_colour_maps_from_sweep_folders(tiny_run, tmp_path):
    # lay the tiny run out as the two points at 25 deg of the with/without sweeps
    runs = tmp_path / "runs"
    for sweep in ("with_without_coupled", "with_without_segregation"):
        shutil.copytree(tiny_run, runs / "sweeps" / sweep / "theta_deg-25")
    table = tmp_path / "paper_measurements.md"  # not docs/results/: a test writes nothing into the repository
    rc = make_figures.main(["--no-run", "--runs", str(runs), "--only", "with_without", "--table", str(table)])
    assert rc == 0 and "### with_without" in table.read_text()
    png = runs / "figures" / "fig_with_without_evolution_theta25.png"
    assert _is_png(png)
    meas = json.loads((runs / "figures" / "measurements.json").read_text())
    assert meas["with_without"]["25"]["max_abs_df"] == 0.0  # the same run twice
    assert not (runs / "figures" / "fig_with_without_evolution.png").exists()  # 31 deg not run: skipped


def test_contour_onset_and_saturation_helpers():
    x = np.linspace(0.0, 100.0, 11)
    f = np.outer(np.ones_like(x), np.array([0.5, 0.5]))
    f[:, 0] = 0.5 + 0.005 * x  # reaches 0.8 at x = 60, at most 1.0
    assert make_figures.first_x_reaching({"x": x, "f": f}, 0.8) == pytest.approx(60.0)
    assert make_figures.first_x_reaching({"x": x, "f": f}, 1.01) is None
    y = 1.0 - np.exp(-x / 10.0)
    assert make_figures.saturation_x(x, y) == pytest.approx(30.0)  # first station past 95 % of y(L)


def test_contour_onset_below_the_inlet_value():
    x = np.linspace(0.0, 100.0, 11)
    f = np.full((11, 3), 0.5)
    f[:, 2] = 0.5 - 0.004 * x  # the surface depletes: f = 0.2 at x = 75
    assert make_figures.first_x_reaching({"x": x, "f": f}, 0.2) == pytest.approx(75.0)
    assert make_figures.first_x_reaching({"x": x, "f": f}, 0.5) == 0.0


def test_settling_distance_of_a_non_monotone_curve():
    x = np.linspace(0.0, 100.0, 101)
    y = np.where(x < 20, 10.0 - x / 4.0, 5.0 + (x - 20) / 4.0)  # dips to 5 at x = 20, rises
    y = np.minimum(y, 12.0)  # then flat at 12 from x = 48
    assert make_figures.settling_x(x, y) == pytest.approx(47.0)  # within 5 % of (12 - 5) of the end from x = 47
