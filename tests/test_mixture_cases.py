"""Case files of mixtures of N species: the syntax, the refusals (exit 2 naming the key) and the model built."""

import textwrap

import numpy as np
import pytest
from conftest import CASES, run_cli

from chutefem.case_model import build_model
from chutefem.errors import InputError
from chutefem.loading import load_case

TERNARY = textwrap.dedent("""\
    name: t3
    scene: coupled
    material:
      species:
        - {name: glass, density: 1.0}
        - {name: alumina, density: 1.6}
        - {name: steel, density: 3.1}
    inlet:
      concentration: {profile: uniform, values: {glass: 0.4, alumina: 0.3, steel: 0.3}}
    numerics: {nx: 10, nxi: 5}
    """)


def _write(tmp_path, text, name="case.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_issue_syntax_builds_the_ternary_model(tmp_path):
    case = load_case(_write(tmp_path, TERNARY))
    model = build_model(case)
    assert model.mixture.names == ("glass", "alumina", "steel") and model.laws.ratios == (1.6, 3.1)
    y = np.linspace(0.0, 25.0, 7)
    assert np.array([f(y) for f in model.inlet.fractions]) == pytest.approx(np.full((2, 7), 0.3))
    # Q = phi int rho u, every species' flux phi r_i int f_i u (linear inlet of mean 5 on h0 = 25)
    assert model.Q == pytest.approx(0.58 * 125.0 * (0.4 + 0.3 * 1.6 + 0.3 * 3.1), rel=1e-13)
    assert model.Q_species == pytest.approx((0.58 * 125.0 * 0.3 * 1.6, 0.58 * 125.0 * 0.3 * 3.1), rel=1e-13)
    assert load_case(CASES / "ternary.yaml").material.species is not None


def test_densities_in_any_unit_and_order(tmp_path):
    """Only the ratios to the lightest enter; the lightest is the reference wherever it is listed."""
    text = TERNARY.replace("{name: glass, density: 1.0}", "{name: steel2, density: 7750.0}") \
        .replace("{name: alumina, density: 1.6}", "{name: glass, density: 2500.0}") \
        .replace("{name: steel, density: 3.1}", "{name: alumina, density: 4000.0}") \
        .replace("values: {glass: 0.4, alumina: 0.3, steel: 0.3}", "values: {glass: 0.4, alumina: 0.3, steel2: 0.3}")
    model = build_model(load_case(_write(tmp_path, text)))
    assert model.mixture.names == ("glass", "steel2", "alumina")
    assert model.laws.ratios == pytest.approx((3.1, 1.6), rel=1e-15)


def test_mixture_table_one_column_per_species(tmp_path):
    (tmp_path / "f.csv").write_text("y,steel,glass,alumina\n0,0.6,0.1,0.3\n12.5,0.3,0.4,0.3\n25,0.0,0.9,0.1\n")
    text = TERNARY.replace("{profile: uniform, values: {glass: 0.4, alumina: 0.3, steel: 0.3}}",
                           "{profile: table, file: f.csv}")
    model = build_model(load_case(_write(tmp_path, text)))
    y = np.linspace(0.0, 25.0, 101)
    alumina, steel = (f(y) for f in model.inlet.fractions)
    assert alumina[0] == pytest.approx(0.3) and steel[0] == pytest.approx(0.6) and steel[-1] == pytest.approx(0.0)
    assert (alumina >= 0).all() and (steel >= 0).all() and (alumina + steel <= 1.0 + 1e-15).all()


def test_binary_species_list_is_the_density_ratio_shortcut(tmp_path):
    text = TERNARY.replace("    - {name: alumina, density: 1.6}\n", "").replace(
        "values: {glass: 0.4, alumina: 0.3, steel: 0.3}", "values: {glass: 0.5, steel: 0.5}").replace(
        "density: 3.1", "density: 2.0")
    listed, shortcut = build_model(load_case(_write(tmp_path, text))), build_model(load_case(None))
    assert listed.laws == shortcut.laws and listed.Q == shortcut.Q and listed.Q_species == shortcut.Q_species


# (description, edit of TERNARY, words the message must contain)
BAD = [
    ("sum not one", ("steel: 0.3}", "steel: 0.31}"), ["inlet.concentration", "sum to", "not 1"]),
    ("negative fraction", ("glass: 0.4, alumina: 0.3", "glass: 0.8, alumina: -0.1"),
     ["inlet.concentration", "values.alumina", "[0, 1]"]),
    ("name twice", ("{name: alumina, density: 1.6}", "{name: glass, density: 1.6}"),
     ["material.species", "'glass' is given twice"]),
    ("with density_ratio", ("material:\n", "material:\n  density_ratio: 2.0\n"),
     ["material.species and material.density_ratio"]),
    ("missing fraction", ("values: {glass: 0.4, alumina: 0.3, steel: 0.3}", "values: {glass: 0.7, steel: 0.3}"),
     ["inlet.concentration.values", "missing: alumina"]),
    ("unknown species", ("steel: 0.3}", "steel: 0.3, iron: 0.0}"), ["not a species: iron"]),
    ("value for a list", ("{profile: uniform, values: {glass: 0.4, alumina: 0.3, steel: 0.3}}",
                          "{profile: uniform, value: 0.5}"), ["inlet.concentration.values is needed"]),
    ("bad name", ("{name: alumina,", "{name: 2nd,"), ["material.species.1.name"]),
    ("zero density", ("density: 1.6", "density: 0"), ["material.species.1.density", "greater than 0"]),
    ("galerkin", ("numerics: {nx: 10, nxi: 5}", "numerics: {nx: 10, nxi: 5, species_scheme: galerkin}"),
     ["numerics.species_scheme = galerkin", "box scheme"]),
    ("degree 2", ("numerics: {nx: 10, nxi: 5}", "numerics: {nx: 10, nxi: 5, degree: 2}"),
     ["numerics.degree = 2", "box scheme"]),
    ("logit", ("numerics: {nx: 10, nxi: 5}", "numerics: {nx: 10, nxi: 5, species_unknown: logit}"),
     ["numerics.species_unknown = logit"]),
    ("flow scene", ("scene: coupled", "scene: flow"), ["scene 'flow'"]),
]


@pytest.mark.parametrize("label,edit,words", BAD, ids=[b[0] for b in BAD])
def test_bad_mixture_is_refused_naming_the_key(tmp_path, label, edit, words):
    text = TERNARY.replace(*edit)
    assert text != TERNARY
    with pytest.raises(InputError) as exc:
        load_case(_write(tmp_path, text))
    msg = " ".join(str(exc.value).split())
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


def test_more_than_eight_species_refused(tmp_path):
    species = "".join(f"    - {{name: s{i}, density: {1.0 + i / 10}}}\n" for i in range(9))
    values = ", ".join(f"s{i}: {1 / 9!r}" for i in range(9))
    text = TERNARY.split("    - {name: glass")[0] + species + TERNARY.split("steel, density: 3.1}\n")[1].replace(
        "glass: 0.4, alumina: 0.3, steel: 0.3", values)
    with pytest.raises(InputError, match="material.species lists 9 species: a mixture has 2 to 8"):
        load_case(_write(tmp_path, text))


def test_bad_tables_are_refused(tmp_path):
    text = TERNARY.replace("{profile: uniform, values: {glass: 0.4, alumina: 0.3, steel: 0.3}}",
                           "{profile: table, file: f.csv}")
    for table, words in [("y,glass,steel\n0,0.5,0.5\n25,0.5,0.5\n", "header line y,glass,alumina,steel"),
                         ("y,glass,alumina,steel\n0,0.5,0.3,0.3\n25,0.4,0.3,0.3\n", "data row 1 sum to"),
                         ("y,glass,alumina,steel\n0,1.2,-0.1,-0.1\n25,0.4,0.3,0.3\n", "[0, 1]")]:
        (tmp_path / "f.csv").write_text(table)
        with pytest.raises(InputError) as exc:
            load_case(_write(tmp_path, text))
        assert "inlet.concentration.file" in str(exc.value) and words in str(exc.value), str(exc.value)


def test_cli_exit_two_and_nothing_written(tmp_path):
    """The refusals reach the user as exit 2, one paragraph naming the key, no traceback, no output folder."""
    bad = _write(tmp_path, TERNARY.replace("steel: 0.3}", "steel: 0.29}"))
    res = run_cli("run", bad, "--out", tmp_path / "out")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "inlet.concentration" in res.stderr and "sum to" in res.stderr
    assert not (tmp_path / "out").exists()
    res = run_cli("run", CASES / "ternary.yaml", "--method", "baseline", "--out", tmp_path / "b")
    assert res.returncode == 2 and "binary mixtures only" in " ".join(res.stderr.split())
    assert not (tmp_path / "b").exists()
