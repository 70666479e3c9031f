"""Stiff / extreme cases, fast CI subset of benchmarks/stiff_matrix.py (< 90 s total).

Every case must either succeed honestly (exit 0, f in [0, 1], flux error at
round-off) or fail cleanly (exit 1 solver / 2 input, a one-paragraph message
with no traceback, and no output folder that looks finished). Where the marching
solver converges the FEM must too: every row here that a method is documented to solve
(docs/stiff-cases.md) is required to converge (both ends of the flowing window, f_T near
0 and 1, a 10 d chute, r = 10), and r = 5, 10 and the near-plug inlet on graded meshes also
to agree with the marching solver within what that page states for their resolution class
(issue 14); the only failures left here are input errors.
"""

import json

import pytest
from conftest import CASES, FEM_50x10, cli_sets, run_cli

FEM = ["--method", "fem", "--set", "numerics.nx=100", "--set", "numerics.nxi=20"]
FEM_COARSE = ["--method", "fem", *cli_sets(FEM_50x10)]
MARCH = ["--method", "marching", "--set", "numerics.nxi=40", "--set", "numerics.surface_grading=10"]
# the CI size of the stiff matrix, graded as the paper's meshes (10 to the surface and to the inlet)
FEM_GRADED = FEM + ["--set", "numerics.surface_grading=10", "--set", "numerics.inlet_grading=10"]
# the stiff matrix's near-plug inlet (benchmarks/stiff_matrix.py plug_table): u = 5 above a 1 d sheared base layer
PLUG = "y,u\n0,0\n0.25,1.25\n0.5,2.5\n0.75,3.75\n1,5\n2,5\n25,5\n"

F_TOL = 1e-12  # round-off below 0 / above 1 (the marching r = 10 run reaches f_min = -5e-13)


def check_outcome(res, out):
    """Exit 0 with a sound result, or exit 1/2 with a clean one-paragraph failure."""
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    if res.returncode == 0:
        s = json.loads((out / "summary.json").read_text())
        assert s["converged"] is True
        assert s["flux_error"] <= 1e-10, s["flux_error"]
        if s.get("f_min") is not None:
            assert -F_TOL <= s["f_min"] <= s["f_max"] <= 1 + F_TOL, (s["f_min"], s["f_max"])
        return s
    assert res.returncode in (1, 2), (res.returncode, res.stderr)
    msg = res.stderr.strip()
    assert msg.startswith("error:"), msg
    assert "\n\n" not in msg and "internal error" not in msg, msg  # one paragraph, not a bug
    if res.returncode == 1:
        words = " ".join(msg.split())
        assert "stage '" in words and "largest residual" in words, words
    # nothing that looks finished: no target folder; a kept last state is marked unconverged
    assert not out.exists()
    failed = out.parent / f"{out.name}.FAILED"
    if failed.exists():
        assert json.loads((failed / "summary.json").read_text())["converged"] is False
    assert not any("partial" in p.name for p in out.parent.iterdir())
    return None


def run(case, tmp_path, method_args, *sets):
    out = tmp_path / "run"
    args = []
    for s in sets:
        args += ["--set", s]
    res = run_cli("run", case, *method_args, *args, "--out", out, "--force", timeout=120)
    return res, out


@pytest.mark.parametrize("method", ["fem", "marching"])
def test_density_ratio_10_coupled(tmp_path, method):
    res, out = run(CASES / "default.yaml", tmp_path, FEM_COARSE if method == "fem" else MARCH,
                   "material.density_ratio=10")
    s = check_outcome(res, out)
    assert s is not None  # both converge (the FEM since the causal box scheme, docs/numerics.md)


@pytest.mark.parametrize("theta", [20.36, 37.45])
@pytest.mark.parametrize("method", ["fem", "marching"])
def test_flow_scene_near_the_window_ends(tmp_path, theta, method):
    res, out = run(CASES / "flow.yaml", tmp_path, FEM if method == "fem" else MARCH, f"chute.theta_deg={theta}")
    s = check_outcome(res, out)
    assert s is not None, res.stderr  # both methods solve both ends of the window (docs/stiff-cases.md)
    assert s["h_outlet"] > 0


@pytest.mark.parametrize("f_t", [0.01, 0.99])
def test_inlet_fraction_near_pure(tmp_path, f_t):
    res, out = run(CASES / "default.yaml", tmp_path, FEM, f"inlet.concentration.value={f_t}")
    assert check_outcome(res, out) is not None, res.stderr


@pytest.mark.parametrize("method", ["fem", "marching"])
def test_very_short_chute(tmp_path, method):
    extra = ["numerics.nx=10"] if method == "fem" else []
    res, out = run(CASES / "default.yaml", tmp_path, FEM if method == "fem" else MARCH, "chute.length=10", *extra)
    s = check_outcome(res, out)
    assert s is not None, res.stderr
    assert abs(s["h_outlet"] / 25.0 - 1) < 0.05  # ten grains downstream the layer has barely changed


def test_slip_at_the_mean_velocity_is_an_input_error(tmp_path):
    res, out = run(CASES / "default.yaml", tmp_path, MARCH, "base.slip_velocity=5")
    assert res.returncode == 2 and "slip_velocity" in res.stderr
    check_outcome(res, out)


def test_density_ratio_10_on_a_small_graded_mesh_converges(tmp_path):
    """Once a zero pivot in the r continuation (named as such); since the causal box scheme the
    marching start converges in 7 Newton iterations (measured), so it must converge."""
    res, out = run(CASES / "default.yaml", tmp_path,
                   ["--method", "fem", "--set", "numerics.nx=60", "--set", "numerics.nxi=12"],
                   "material.density_ratio=10", "numerics.surface_grading=10")
    assert check_outcome(res, out) is not None, res.stderr


def converged_and_agreeing(res, out):
    """Converged (f in [0, 1], flux conserved: check_outcome) and within the FEM-marching difference
    docs/stiff-cases.md states for the mesh's resolution class (the run's own cross-check against
    the marching solution on the same cells across the layer, runs/crosscheck.py)."""
    s = check_outcome(res, out)
    assert s is not None, res.stderr
    d = s["marching_difference"]
    assert d["resolution_class"] is not None and d["within_bounds"], d
    assert not any("differ by more than documented" in w for w in s["warnings"]), s["warnings"]
    return s, d["differences"]


@pytest.mark.parametrize("r", [5, 10])
def test_density_ratio_converges_on_graded_meshes(tmp_path, r):
    """Issue 14: r = 10 (and 5) at CI size graded 10/10 converges and agrees with the marching solver.
    Measured: 5 / 6 Newton iterations; the central scheme in x failed on both (fold near r = 4.8)."""
    res, out = run(CASES / "default.yaml", tmp_path, FEM_GRADED, f"material.density_ratio={r}")
    s, diff = converged_and_agreeing(res, out)
    assert s["h_outlet"] > 25.0  # the heavy mixture thickens the layer (marching: 26.1 at r = 5, 28.6 at 10)


@pytest.mark.parametrize("r", [2, 5])
def test_near_plug_inlet_converges_on_graded_meshes(tmp_path, r):
    """Issue 14 / #20: the near-plug inlet table at CI size graded 10/10 converges and agrees with
    the marching solver (the FEM failed on it from the marching start and in the continuation)."""
    table = tmp_path / "plug.csv"
    table.write_text(PLUG)
    res, out = run(CASES / "default.yaml", tmp_path, FEM_GRADED, "inlet.velocity.profile=table",
                   f"inlet.velocity.file={table}", "inlet.velocity.mean=null", f"material.density_ratio={r}")
    s, diff = converged_and_agreeing(res, out)
    assert abs(s["inlet_flux_representation_error"]) <= 1e-4  # the cells resolve the inlet (inlet_grid.py)


@pytest.mark.parametrize("sets", [["material.density_ratio=20"], ["material.density_ratio=5", "chute.theta_deg=20.36"],
                                  ["material.density_ratio=5", "inlet.concentration.value=0.99"]],
                         ids=["r20", "r5_theta20.36", "r5_fT0.99"])
def test_conservative_transport_converges_on_graded_meshes(tmp_path, sets):
    """Issue 14: the conservative transport's stiff rows that its logit-Galerkin form failed (at the
    paper's resolution) converge on its box scheme at CI size graded 10/10, every flux conserved
    (check_outcome: f in [0, 1], flux error; the heavy flux too), and agree with the marching solver
    within the CI class. Except near the lower end of the window: at 20.36 deg the layer grows to
    ~83 d on the same 20 cells and the two methods' h differ by 3.7e-2 (measured), above the CI
    bound, which the run's cross-check reports as a warning (asserted: it does not go unmentioned)."""
    res, out = run(CASES / "default.yaml", tmp_path, FEM_GRADED, "model.transport=conservative", *sets)
    if "chute.theta_deg=20.36" in sets:
        s = check_outcome(res, out)
        assert s is not None, res.stderr
        assert any("differ by more than documented" in w for w in s["warnings"]), s["warnings"]
    else:
        s, diff = converged_and_agreeing(res, out)
    assert abs(s["species_flux_drift"]) <= 1e-10, s["species_flux_drift"]
