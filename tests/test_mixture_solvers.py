"""Mixtures of N species in both solvers: the exact reductions, sum f_i = 1 and the bounds, FEM against
marching. CI-size meshes: the reductions hold on any mesh (they are properties of the discrete equations)."""

import json

import numpy as np
import pytest
from conftest import CASES

from chutefem.loading import load_case
from chutefem.runs.dispatch import quiet, solve

SMALL = ["numerics.nx=60", "numerics.nxi=20", "chute.length=600"]
# the marching solver's adaptive steps follow each species' error, so a species split in two takes other
# steps (within numerics.rtol); on the same fixed steps its discrete equations reduce exactly, and its
# per-station Newton tolerance (1e-10 by default, accumulating to ~2e-10 over 300 stations) is tightened
FIXED_STEPS = ["numerics.dx=2.0", "numerics.newton_rtol=1e-12"]
SPECIES_BINARY = ["material.species=[{name: glass, density: 1.0}, {name: steel, density: 2.0}]",
                  "inlet.concentration.values={glass: 0.5, steel: 0.5}"]
HEAVY_PAIR = ["material.species=[{name: L, density: 1.0}, {name: A, density: 2.0}, {name: B, density: 2.0}]",
              "inlet.concentration.values={L: 0.5, A: 0.3, B: 0.2}"]
LIGHT_PAIR = ["material.species=[{name: P, density: 1.0}, {name: Q, density: 1.0}, {name: H, density: 2.0}]",
              "inlet.concentration.values={P: 0.2, Q: 0.3, H: 0.5}"]
METHODS = ("fem", "marching")
# (profiles, y_com, f, ratio) bounds of the equal-density reductions, within 1.5x of the figures measured
EQUAL_DENSITY_LIMITS = {("fem", "heavy"): (6.5e-13, 4.5e-13, 1.8e-12, 1.9e-13),
                        ("fem", "light"): (2.7e-13, 1.7e-13, 6.9e-14, 1.8e-12),
                        ("marching", "heavy"): (1.5e-12, 8e-13, 1.4e-11, 1.2e-14),
                        ("marching", "light"): (2.3e-13, 7e-14, 1.2e-13, 5.5e-14)}
# the marching solver's mass flux at every station: its per-station Newton tolerance accumulated along x
MARCHING_FLUX = 1.6e-13


def _solve(overrides, method, fixed=False):
    return solve(load_case(None, [*SMALL, *(FIXED_STEPS if fixed else []), *overrides]), method, log=quiet)


@pytest.fixture(scope="module", params=METHODS)
def binary(request):
    return request.param, _solve([], request.param)


@pytest.fixture(scope="module")
def binary_fixed_steps():
    return _solve([], "marching", fixed=True)


def test_binary_species_list_is_the_density_ratio_case(binary, figures):
    """N = 2 given as a species list [light, heavy] solves for the heavy fraction exactly as density_ratio:
    h_outlet and every profile column, relative to the column's largest value."""
    method, ref = binary
    listed = _solve(SPECIES_BINARY, method)
    diffs = [abs(listed.summary["h_outlet"] / ref.summary["h_outlet"] - 1.0)]
    for key, values in ref.profiles.columns().items():
        if values is not None:
            diffs.append(np.abs(listed.profiles.column(key) - values).max() / np.abs(values).max())
    figures.roundoff("h_outlet and every profile column (largest relative difference)", max(diffs))
    assert np.array_equal(listed.profiles.column("ycom_steel"), listed.profiles.ycom_H)


@pytest.mark.parametrize("pair", ["heavy", "light"])
def test_two_species_of_equal_density_are_the_binary(binary, binary_fixed_steps, pair, figures):
    """N = 3 with two species of equal density equals the binary with their summed fraction, and their
    fraction ratio stays at its inlet value, at every node of both solvers.

    The marching solver on fixed steps (FIXED_STEPS). What is left is each solver's Newton
    tolerance, not round-off: bounded within 1.5x."""
    method, ref = binary
    fixed = method == "marching"
    ref = binary_fixed_steps if fixed else ref
    sol = _solve(HEAVY_PAIR if pair == "heavy" else LIGHT_PAIR, method, fixed)
    f = sol.species_fields()
    profiles = [np.abs(sol.profiles.column(k) - ref.profiles.column(k)).max() / np.abs(ref.profiles.column(k)).max()
                for k in ("h", "v_avg", "dycom")]
    if pair == "heavy":
        together, ratio, inlet_ratio = f["A"] + f["B"], f["A"] / f["B"], 1.5
        ycom = max(np.abs(sol.profiles.column("ycom_A") - ref.profiles.ycom_H).max(),
                   np.abs(sol.profiles.column("ycom_L") - ref.profiles.ycom_L).max())
    else:
        together, ratio, inlet_ratio = f["H"], f["Q"] / f["P"], 1.5
        ycom = np.abs(sol.profiles.column("ycom_Q") - ref.profiles.ycom_L).max()
    limits = EQUAL_DENSITY_LIMITS[(method, pair)]
    figures.below("h, v_avg, Delta y_com (largest relative difference)", max(profiles), limits[0])
    figures.below("y_com [d]", ycom, limits[1])
    figures.below("f of the pair against the binary's f, every node", np.abs(together - ref.fields["f"]).max(),
                  limits[2])
    figures.below("the pair's fraction ratio against its inlet value, every node", np.abs(ratio - inlet_ratio).max(),
                  limits[3])


@pytest.fixture(scope="module", params=METHODS)
def ternary(request):
    case = load_case(CASES / "ternary.yaml", SMALL)
    return request.param, solve(case, request.param, log=quiet)


def test_fractions_sum_to_one_and_stay_in_the_unit_interval(ternary, figures):
    """sum f_i = 1 at every node and every f_i in [0, 1], to round-off; the summary's ranges are the fields'."""
    method, sol = ternary
    f = sol.species_fields()
    assert list(f) == ["glass", "alumina", "steel"]
    figures.roundoff("max |sum f_i - 1|", np.abs(sum(f.values()) - 1.0).max())
    figures.roundoff("largest excursion out of [0, 1]",
                     max(max(-fi.min(), fi.max() - 1.0, 0.0) for fi in f.values()))
    for name, fi in f.items():
        entry = sol.summary["species"][name]
        assert (entry["f_min"], entry["f_max"]) == (float(fi.min()), float(fi.max()))
    # the mass flux at every column (FEM) or station (marching): the FEM's telescoping sums at
    # round-off, the marching solver's per-station Newton tolerance accumulated along x
    if method == "fem":
        figures.roundoff("mass flux at every column (relative)", sol.summary["flux_error"])
    else:
        figures.below("mass flux at every station (relative; Newton)", sol.summary["flux_error"], MARCHING_FLUX)


def test_ternary_outputs(ternary, tmp_path):
    method, sol = ternary
    folder = sol.write(tmp_path / method)
    header = (folder / "profiles.csv").read_text().splitlines()[0].split(",")
    assert header == ["x", "h", "v_avg", "dycom", "q", "ycom_glass", "ycom_alumina", "ycom_steel", "q_alumina",
                      "q_steel"]
    s = sol.summary
    assert list(s["species"]) == ["glass", "alumina", "steel"]
    for entry in s["species"].values():
        assert {"ycom_outlet", "flux_drift", "L_seg", "f_min", "f_max", "density_ratio"} <= set(entry)
        assert entry["L_seg"] is not None or "too short" in entry["L_seg_reason"]
    # the heaviest sinks, the lightest rises: Delta y_com = y_com,glass - y_com,steel grows from 0
    ycom = {n: e["ycom_outlet"] for n, e in s["species"].items()}
    assert s["dycom_outlet"] == pytest.approx(ycom["glass"] - ycom["steel"])
    assert s["dycom_outlet"] > 1.0 > abs(s["dycom_inlet"])
    with np.load(folder / "fields.npz") as z:
        assert {"u", "f_glass", "f_alumina", "f_steel"} <= set(z.files) and "f" not in z.files
    # the field file shows every species by name, f_<name> and v_seg_<name> in place of f and v_seg
    import meshio

    species = [f"f_{n}" for n in ("glass", "alumina", "steel")]
    seg = [f"v_seg_{n}" for n in ("glass", "alumina", "steel")]
    units = json.loads((folder / "summary.json").read_text())["field_units"]
    m = meshio.read(folder / "fields.vtu")
    assert list(m.point_data) == list(units) and "f" not in units and "v_seg" not in units
    assert [n for n in units if n.startswith(("f_", "v_seg_"))] == species + seg
    assert all(units[n] == "1" for n in species) and all(units[n] == "sqrt(g d)" for n in seg)
    total = sum(m.point_data[n] for n in species)
    assert np.max(np.abs(total - 1.0)) < 1e-12
    surface = m.point_data["xi"] == 1.0
    assert surface.any() and all(np.isnan(m.point_data[n][surface]).all() for n in seg)
    assert all(np.isfinite(m.point_data[n][~surface]).all() for n in seg)
    # chutefem plot: one colour map per species, the lightest first
    from chutefem.runs.overview import colour_maps, load_run, plot_runs

    assert [key for key, _, _ in colour_maps(load_run(folder))] == species
    assert plot_runs([folder]).stat().st_size > 0


@pytest.mark.parametrize("ternary", ["fem"], indirect=True)
def test_fem_and_marching_agree_on_the_ternary(ternary, figures):
    """The built-in cross-check on the ternary: the FEM against the marching solution on the same cells
    across the layer, every species' y_com included, within the bounds of the mesh's class.

    60 x 20 cells, L = 600; the differences (max over the stations 0.1 L .. L) are those of two
    discretisations: pinned."""
    _, sol = ternary
    record = sol.summary["marching_difference"]
    diff = record["differences"]
    assert {"ycom_glass", "ycom_alumina", "ycom_steel", "f_steel@1L"} <= set(diff)
    assert record["within_bounds"] is True, record
    figures.pin("h, v_avg (relative)", [diff["h"], diff["v_avg"]])
    figures.pin("Delta y_com, y_com glass, alumina, steel [d]",
                [diff["dycom"], diff["ycom_glass"], diff["ycom_alumina"], diff["ycom_steel"]])


QUATERNARY = ["material.species=[{name: a, density: 1.0}, {name: b, density: 1.4}, {name: c, density: 2.0}, "
              "{name: d, density: 2.6}]", "inlet.concentration.values={a: 0.25, b: 0.25, c: 0.25, d: 0.25}",
              "chute.theta_deg=27"]


def test_quaternary_in_both_solvers(figures):
    """Four species: both solvers converge with every fraction in [0, 1] summing to 1, the far field's
    centres of mass ordered by density (the heavier, the lower; in the developing layer, which thins at
    27 deg, the receding surface carries the heaviest up), and the FEM within its class's bounds of the
    marching solution."""
    fem, march = (_solve(QUATERNARY, m) for m in METHODS)
    for method, sol in zip(METHODS, (fem, march)):
        f = sol.species_fields()
        assert list(f) == ["a", "b", "c", "d"]
        figures.roundoff(f"{method}: max |sum f_i - 1|", np.abs(sum(f.values()) - 1.0).max())
        figures.roundoff(f"{method}: largest excursion out of [0, 1]",
                         max(max(-v.min(), v.max() - 1.0, 0.0) for v in f.values()))
        far = [sol.summary["species"][n]["ycom_inf"] for n in "abcd"]
        assert far == sorted(far, reverse=True)
    diff = fem.summary["marching_difference"]
    assert diff["within_bounds"], diff
    assert {f"ycom_{n}" for n in "abcd"} <= set(diff["differences"])
    d = diff["differences"]
    figures.pin("cross-check h, v_avg (relative)", [d["h"], d["v_avg"]])
    figures.pin("cross-check Delta y_com, y_com a .. d [d]", [d["dycom"], *(d[f"ycom_{n}"] for n in "abcd")])
