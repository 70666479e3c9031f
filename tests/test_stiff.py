"""Stiff / extreme cases, the CI subset of benchmarks/stiff_matrix.py (about 2 min).

Every case must either succeed honestly (exit 0, f in [0, 1] to round-off, the mass flux
conserved: the FEM's to round-off, the marching solver's to its per-station Newton
tolerance, held within 1.5x of the figure measured) or fail cleanly (exit 1 solver / 2
input, a one-paragraph message with no traceback, and no output folder that looks
finished). Every row here that a method is documented to solve (docs/stiff-cases.md) is
required to converge (both ends of the flowing window in the flow and the coupled scene,
f_T near 0 and 1, a 10 d chute, r = 10), and r = 5, 10, the near-plug inlet and the coupled
window ends on graded meshes also to agree with the marching solver within what that page
states for their resolution class; the only failures left here are input errors.
"""

import json

import pytest
from conftest import CASES, FEM_50x10, cli_sets, run_cli
from figures import ROUNDOFF

FEM = ["--method", "fem", "--set", "numerics.nx=100", "--set", "numerics.nxi=20"]
FEM_COARSE = ["--method", "fem", *cli_sets(FEM_50x10)]
MARCH = ["--method", "marching", "--set", "numerics.nxi=40", "--set", "numerics.surface_grading=10"]
# the CI size of the stiff matrix, graded as the paper's meshes (10 to the surface and to the inlet)
FEM_GRADED = FEM + ["--set", "numerics.surface_grading=10", "--set", "numerics.inlet_grading=10"]
# the stiff matrix's near-plug inlet (benchmarks/stiff_matrix.py plug_table): u = 5 above a 1 d sheared base layer
PLUG = "y,u\n0,0\n0.25,1.25\n0.5,2.5\n0.75,3.75\n1,5\n2,5\n25,5\n"

F_TOL = 1e-12  # round-off below 0 / above 1 (the marching r = 10 run reaches f_min = -5e-13)
# the marching solver's mass flux at every station: its per-station Newton tolerance, accumulated
# along x, sets it; bounds 1.5x of the figures measured (in the tests' comments), the FEM's at round-off
# (None: at round-off there too)
MARCHING_FLUX = {"r10": None, "flow_theta20.36": 4.9e-13, "flow_theta37.45": 8.5e-12, "L10": None,
                 "theta20.36": 5.6e-13, "theta37.45": 8.4e-13}  # 3.3e-13, 5.7e-12, 3.8e-13, 5.7e-13


def check_outcome(res, out, figures=None, flux_limit=None):
    """Exit 0 with a sound result, or exit 1/2 with a clean one-paragraph failure. With ``figures``,
    a converged run's mass flux (at round-off, or within ``flux_limit``) and f range are held."""
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    if res.returncode == 0:
        s = json.loads((out / "summary.json").read_text())
        assert s["converged"] is True
        if s.get("f_min") is not None:
            assert -F_TOL <= s["f_min"] <= s["f_max"] <= 1 + F_TOL, (s["f_min"], s["f_max"])
        if figures is None:
            assert s["flux_error"] <= ROUNDOFF, s["flux_error"]
        elif flux_limit is None:
            figures.roundoff(f"{s['method']}: mass flux at every column (relative)", s["flux_error"])
        else:
            figures.below(f"{s['method']}: mass flux at every column (relative; Newton)", s["flux_error"], flux_limit)
        if figures is not None:
            figures.note(f"{s['method']}: Newton iterations", s["newton_iterations"], "the solver's path")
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
def test_density_ratio_10_coupled(tmp_path, method, figures):
    """r = 10, the default case otherwise: both methods converge (FEM 50 x 10, marching nxi 40)."""
    res, out = run(CASES / "default.yaml", tmp_path, FEM_COARSE if method == "fem" else MARCH,
                   "material.density_ratio=10")
    s = check_outcome(res, out, figures, MARCHING_FLUX["r10"] if method == "marching" else None)
    assert s is not None  # both converge (the FEM since the causal box scheme, docs/numerics.md)


@pytest.mark.parametrize("theta", [20.36, 37.45])
@pytest.mark.parametrize("method", ["fem", "marching"])
def test_flow_scene_near_the_window_ends(tmp_path, theta, method, figures):
    """The flow scene near both ends of the flowing window (FEM 100 x 20, marching nxi 40): both methods converge."""
    res, out = run(CASES / "flow.yaml", tmp_path, FEM if method == "fem" else MARCH, f"chute.theta_deg={theta}")
    s = check_outcome(res, out, figures, MARCHING_FLUX[f"flow_theta{theta:g}"] if method == "marching" else None)
    assert s is not None, res.stderr  # both methods solve both ends of the window (docs/stiff-cases.md)
    assert s["h_outlet"] > 0


@pytest.mark.parametrize("theta", [20.36, 37.45])
@pytest.mark.parametrize("method", ["fem", "marching"])
def test_coupled_scene_near_the_window_ends(tmp_path, theta, method, figures):
    """The coupled scene near both ends of the flowing window (FEM 100 x 20 graded 10/10, marching nxi 40): both
    converge.

    The FEM run's built-in cross-check lies within the CI class's bounds at both ends (at
    20.36 deg the layer grows to ~64 d on the same 20 cells: Delta y_com differs by about 1 d,
    near the bound's 1.2 d); the differences are pinned."""
    res, out = run(CASES / "default.yaml", tmp_path, FEM_GRADED if method == "fem" else MARCH,
                   f"chute.theta_deg={theta}")
    s = check_outcome(res, out, figures, MARCHING_FLUX[f"theta{theta:g}"] if method == "marching" else None)
    assert s is not None, res.stderr
    if method == "fem":
        d = s["marching_difference"]
        figures.pin("FEM - marching on the same cells: h, v_avg (relative), Delta y_com [d]",
                    [d["differences"][k] for k in ("h", "v_avg", "dycom")])
        assert d["resolution_class"] is not None and d["within_bounds"], d
        assert not any("differ by more than documented" in w for w in s["warnings"]), s["warnings"]


@pytest.mark.parametrize("f_t", [0.01, 0.99])
def test_inlet_fraction_near_pure(tmp_path, f_t, figures):
    """An inlet heavy fraction near 0 and near 1 (FEM 100 x 20): converges."""
    res, out = run(CASES / "default.yaml", tmp_path, FEM, f"inlet.concentration.value={f_t}")
    assert check_outcome(res, out, figures) is not None, res.stderr


@pytest.mark.parametrize("method", ["fem", "marching"])
def test_very_short_chute(tmp_path, method, figures):
    """A 10 d chute (FEM 10 x 20): both methods converge and the layer has barely changed."""
    extra = ["numerics.nx=10"] if method == "fem" else []
    res, out = run(CASES / "default.yaml", tmp_path, FEM if method == "fem" else MARCH, "chute.length=10", *extra)
    s = check_outcome(res, out, figures, MARCHING_FLUX["L10"] if method == "marching" else None)
    assert s is not None, res.stderr
    assert abs(s["h_outlet"] / 25.0 - 1) < 0.05  # ten grains downstream the layer has barely changed


def test_slip_at_the_mean_velocity_is_an_input_error(tmp_path):
    res, out = run(CASES / "default.yaml", tmp_path, MARCH, "base.slip_velocity=5")
    assert res.returncode == 2 and "slip_velocity" in res.stderr
    check_outcome(res, out)


def test_density_ratio_10_on_a_small_graded_mesh_converges(tmp_path, figures):
    """r = 10 on 60 x 12 graded 10 towards the surface: converges (once a zero pivot in the r continuation).

    Its mass flux is Newton's (measured 2.0e-12), not round-off: the last step stops short."""
    res, out = run(CASES / "default.yaml", tmp_path,
                   ["--method", "fem", "--set", "numerics.nx=60", "--set", "numerics.nxi=12"],
                   "material.density_ratio=10", "numerics.surface_grading=10")
    assert check_outcome(res, out, figures, 2.9e-12) is not None, res.stderr


def converged_and_agreeing(res, out, figures):
    """Converged (f in [0, 1], flux conserved: check_outcome) and within the FEM-marching difference
    docs/stiff-cases.md states for the mesh's resolution class (the run's own cross-check against
    the marching solution on the same cells across the layer, runs/crosscheck.py); the differences,
    discretisation figures, pinned."""
    s = check_outcome(res, out, figures)
    assert s is not None, res.stderr
    d = s["marching_difference"]
    assert d["resolution_class"] is not None and d["within_bounds"], d
    assert not any("differ by more than documented" in w for w in s["warnings"]), s["warnings"]
    figures.pin("FEM - marching on the same cells: h, v_avg (relative), Delta y_com [d]",
                [d["differences"][k] for k in ("h", "v_avg", "dycom")])
    return s, d["differences"]


@pytest.mark.parametrize("r", [5, 10])
def test_density_ratio_converges_on_graded_meshes(tmp_path, r, figures):
    """r = 5 and 10 on 100 x 20 graded 10/10: converge and agree with the marching solver within the CI class.

    The central scheme in x failed on both (its discrete branch folded near r = 4.8)."""
    res, out = run(CASES / "default.yaml", tmp_path, FEM_GRADED, f"material.density_ratio={r}")
    s, diff = converged_and_agreeing(res, out, figures)
    assert s["h_outlet"] > 25.0  # the heavy mixture thickens the layer (marching: 26.1 at r = 5, 28.6 at 10)


@pytest.mark.parametrize("r", [2, 5])
def test_near_plug_inlet_converges_on_graded_meshes(tmp_path, r, figures):
    """The near-plug inlet table, r = 2 and 5, on 100 x 20 graded 10/10: converges and agrees within the CI class."""
    table = tmp_path / "plug.csv"
    table.write_text(PLUG)
    res, out = run(CASES / "default.yaml", tmp_path, FEM_GRADED, "inlet.velocity.profile=table",
                   f"inlet.velocity.file={table}", "inlet.velocity.mean=null", f"material.density_ratio={r}")
    s, diff = converged_and_agreeing(res, out, figures)
    assert abs(s["inlet_flux_representation_error"]) <= 1e-4  # the cells resolve the inlet (inlet_grid.py)


@pytest.mark.parametrize("sets", [["material.density_ratio=20"], ["material.density_ratio=5", "chute.theta_deg=20.36"],
                                  ["material.density_ratio=5", "inlet.concentration.value=0.99"]],
                         ids=["r20", "r5_theta20.36", "r5_fT0.99"])
def test_conservative_transport_converges_on_graded_meshes(tmp_path, sets, figures):
    """Conservative transport, r = 20, r = 5 at 20.36 deg, r = 5 with f_T = 0.99, on 100 x 20 graded 10/10: converge.

    Every flux conserved to round-off (the heavy flux too), and within the CI class of the
    marching solver, except near the lower end of the window: at 20.36 deg the layer grows to
    ~83 d on the same 20 cells and the two methods' h differ by more than the CI bound, which
    the run's cross-check reports as a warning (asserted: it does not go unmentioned)."""
    res, out = run(CASES / "default.yaml", tmp_path, FEM_GRADED, "model.transport=conservative", *sets)
    if "chute.theta_deg=20.36" in sets:
        s = check_outcome(res, out, figures)
        assert s is not None, res.stderr
        assert any("differ by more than documented" in w for w in s["warnings"]), s["warnings"]
        d = s["marching_difference"]["differences"]
        figures.pin("FEM - marching on the same cells: h, v_avg (relative), Delta y_com [d]",
                    [d[k] for k in ("h", "v_avg", "dycom")])
    else:
        s, diff = converged_and_agreeing(res, out, figures)
    figures.roundoff("heavy flux at every column (relative)", abs(s["species_flux_drift"]))
