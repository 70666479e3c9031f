"""Case files: the schema, the scene rules and the bad-input messages."""

import textwrap

import pytest
import yaml
from conftest import CASES, run_cli

from chutefem.loading import load_case
from chutefem.schema import Case

GOOD = textwrap.dedent("""\
    name: t
    scene: coupled
    chute: {theta_deg: 25.0, length: 1000.0}
    material: {density_ratio: 2.0}
    inlet:
      height: 25.0
      velocity: {profile: linear, mean: 5.0}
      concentration: {profile: uniform, value: 0.5}
    numerics: {nx: 10, nxi: 5}
    """)


def _write(tmp_path, text, name="case.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_shipped_case_validates():
    files = sorted(CASES.rglob("*.yaml"))
    assert files
    res = run_cli("validate", *files)
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("valid") == len(files)


def test_default_yaml_is_the_built_in_default():
    data = yaml.safe_load((CASES / "default.yaml").read_text())
    assert load_case(CASES / "default.yaml") == Case()
    assert data["name"] == Case().name


def test_set_overrides_any_field(tmp_path):
    case = load_case(_write(tmp_path, GOOD), ["chute.theta_deg=29", "numerics.supg=false", "inlet.velocity.mean=4"])
    assert case.chute.theta_deg == 29.0 and case.numerics.supg is False and case.inlet.velocity.mean == 4.0


# (description, yaml edit, words the message must contain)
BAD = [
    ("yaml syntax", GOOD.replace("chute: {theta_deg: 25.0, length: 1000.0}", "chute: {theta_deg: 25.0, length"),
     ["not valid YAML", "line"]),
    ("yaml tabs", GOOD.replace("  height", "\theight"), ["not valid YAML"]),
    ("not a mapping", "- 1\n- 2\n", ["YAML mapping"]),
    ("unknown top key", GOOD + "solver: {x: 1}\n", ["unknown key 'solver'"]),
    ("unknown nested key", GOOD.replace("theta_deg: 25.0", "thta_deg: 25.0"),
     ["chute.thta_deg", "did you mean 'theta_deg'"]),
    ("misspelt scene", GOOD.replace("scene: coupled", "scene: coupld"),
     ["scene", "'flow', 'segregation' or 'coupled'"]),
    ("wrong type theta", GOOD.replace("theta_deg: 25.0", "theta_deg: steep"), ["chute.theta_deg", "valid number"]),
    ("wrong type block", GOOD.replace("chute: {theta_deg: 25.0, length: 1000.0}", "chute: 25"), ["chute"]),
    ("wrong type nx", GOOD.replace("nx: 10", "nx: 10.5"), ["numerics.nx", "integer"]),
    ("theta zero", GOOD.replace("theta_deg: 25.0", "theta_deg: 0"), ["chute.theta_deg", "greater than 0"]),
    ("theta 90", GOOD.replace("theta_deg: 25.0", "theta_deg: 90"), ["chute.theta_deg", "less than 90"]),
    ("theta outside window", GOOD.replace("theta_deg: 25.0", "theta_deg: 19"), ["flowing window", "20.16"]),
    ("phi zero", GOOD.replace("material: {density_ratio: 2.0}", "material: {density_ratio: 2.0, solids_fraction: 0}"),
     ["material.solids_fraction", "greater than 0"]),
    ("phi too large",
     GOOD.replace("material: {density_ratio: 2.0}", "material: {density_ratio: 2.0, solids_fraction: 0.8}"),
     ["material.solids_fraction", "0.74"]),
    ("density ratio below one", GOOD.replace("density_ratio: 2.0", "density_ratio: 0.5"),
     ["material.density_ratio", "greater than or equal to 1"]),
    ("f negative", GOOD.replace("value: 0.5", "value: -0.1"),
     ["inlet.concentration.value", "greater than or equal to 0"]),
    ("f above one", GOOD.replace("value: 0.5", "value: 1.2"), ["inlet.concentration.value", "less than or equal to 1"]),
    ("f pure species", GOOD.replace("value: 0.5", "value: 1.0"), ["inlet.concentration", "single species"]),
    ("height zero", GOOD.replace("height: 25.0", "height: 0"), ["inlet.height", "greater than 0"]),
    ("length negative", GOOD.replace("length: 1000.0", "length: -5"), ["chute.length", "greater than 0"]),
    ("mean velocity zero", GOOD.replace("mean: 5.0", "mean: 0"), ["inlet.velocity.mean", "greater than 0"]),
    ("mu_s above mu_m",
     GOOD.replace("material: {density_ratio: 2.0}", "material: {density_ratio: 2.0, mu_s: 0.9, mu_m: 0.8}"),
     ["material", "mu_s", "smaller than mu_m"]),
    ("I0 negative", GOOD.replace("material: {density_ratio: 2.0}", "material: {density_ratio: 2.0, I0: -1}"),
     ["material.I0"]),
    ("anisotropy too large", GOOD.replace("material: {density_ratio: 2.0}", "material: {density_ratio: 2.0, a: 3.0}"),
     ["material.a", "1 - a tan(theta)"]),
    ("flow scene with concentration",
     GOOD.replace("scene: coupled", "scene: flow").replace("material: {density_ratio: 2.0}\n", ""),
     ["scene 'flow'", "inlet.concentration"]),
    ("flow scene with density ratio",
     GOOD.replace("scene: coupled", "scene: flow").replace("  concentration: {profile: uniform, value: 0.5}\n", ""),
     ["density_ratio", "monodisperse"]),
    ("flow block in coupled scene", GOOD + "flow: {kind: fully_developed}\n", ["block 'flow'", "segregation"]),
    ("bad prescribed kind", GOOD.replace("scene: coupled", "scene: segregation") + "flow: {kind: plug}\n",
     ["flow.kind", "fully_developed"]),
    ("shear rate on fully developed",
     GOOD.replace("scene: coupled", "scene: segregation") + "flow: {kind: fully_developed, shear_rate: 0.3}\n",
     ["flow", "uniform_shear"]),
    ("slip fraction out of range",
     GOOD.replace("scene: coupled", "scene: segregation") + "flow: {kind: uniform_shear, slip_fraction: 1.5}\n",
     ["flow.slip_fraction", "less than 1"]),
    ("slip twice",
     GOOD.replace("scene: coupled", "scene: segregation")
     + "base: {slip_velocity: 1.0}\nflow: {kind: uniform_shear, slip_fraction: 0.1}\n",
     ["slip_fraction", "base.slip_velocity"]),
    ("slip faster than mean", GOOD + "base: {slip_velocity: 6.0}\n", ["base.slip_velocity", "inlet mean velocity"]),
    ("unknown profile", GOOD.replace("profile: linear", "profile: parabolic"),
     ["inlet.velocity.profile", "'linear', 'bagnold' or 'table'"]),
    ("table without file", GOOD.replace("profile: linear, mean: 5.0", "profile: table"),
     ["inlet.velocity", "needs 'file"]),
    ("table file missing", GOOD.replace("profile: linear, mean: 5.0", "profile: table, file: nowhere.csv"),
     ["inlet.velocity", "nowhere.csv", "does not exist"]),
    ("bad name", GOOD.replace("name: t", "name: 'a/b'"), ["name", "pattern"]),
    ("grading below one", GOOD.replace("nx: 10, nxi: 5", "nx: 10, nxi: 5, surface_grading: 0.5"),
     ["numerics.surface_grading"]),
    ("petsc option with a dash", GOOD.replace("nx: 10, nxi: 5", "nx: 10, nxi: 5, petsc_options: {-ksp_rtol: 1.0e-8}"),
     ["numerics.petsc_options", "'-ksp_rtol' is not a PETSc option name", "without the leading '-'"]),
    ("petsc option of a numerics key",
     GOOD.replace("nx: 10, nxi: 5", "nx: 10, nxi: 5, petsc_options: {snes_rtol: 1.0e-8}"),
     ["numerics.petsc_options", "'snes_rtol' is set by numerics.newton_rtol"]),
    ("petsc option a list", GOOD.replace("nx: 10, nxi: 5", "nx: 10, nxi: 5, petsc_options: {ksp_rtol: [1, 2]}"),
     ["numerics.petsc_options.ksp_rtol"]),
    ("petsc options not a mapping", GOOD.replace("nx: 10, nxi: 5", "nx: 10, nxi: 5, petsc_options: [ksp_rtol]"),
     ["numerics.petsc_options", "dictionary"]),
]


@pytest.mark.parametrize("label,text,words", BAD, ids=[b[0] for b in BAD])
def test_bad_case_is_rejected_with_named_cause(tmp_path, label, text, words):
    res = run_cli("validate", _write(tmp_path, text))
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout
    msg = " ".join(res.stderr.split())
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


TABLES = [
    ("non-monotone y", "y,u\n0,0\n2,1\n1,2\n", ["strictly increasing"]),
    ("NaN entry", "y,u\n0,0\n1,nan\n2,2\n", ["NaN"]),
    ("wrong columns", "y,u,z\n0,0,1\n1,1,1\n", ["two columns"]),
    ("text in table", "y,u\n0,zero\n1,1\n", ["NaN"]),
    ("single row", "y,u\n0,1\n", ["at least two rows"]),
    ("negative y", "y,u\n-1,0\n1,1\n", [">= 0"]),
    ("negative velocity", "y,u\n0,-1\n1,1\n", ["must lie in"]),
]


@pytest.mark.parametrize("label,table,words", TABLES, ids=[t[0] for t in TABLES])
def test_malformed_table_is_rejected(tmp_path, label, table, words):
    (tmp_path / "u.csv").write_text(table)
    text = GOOD.replace("profile: linear, mean: 5.0", "profile: table, file: u.csv")
    res = run_cli("validate", _write(tmp_path, text))
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    msg = " ".join(res.stderr.split())
    assert "inlet.velocity" in msg
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


def test_concentration_table_outside_unit_interval(tmp_path):
    (tmp_path / "f.csv").write_text("y,f\n0,0.5\n10,1.3\n25,0.2\n")
    text = GOOD.replace("profile: uniform, value: 0.5", "profile: table, file: f.csv")
    res = run_cli("validate", _write(tmp_path, text))
    assert res.returncode == 2 and "inlet.concentration" in res.stderr and "[0, 1]" in res.stderr


def test_bad_override_is_an_input_error(tmp_path):
    res = run_cli("validate", _write(tmp_path, GOOD), "--set", "chute.theta_deg")
    assert res.returncode == 2 and "key.path=value" in res.stderr
    res = run_cli("validate", _write(tmp_path, GOOD), "--set", "chute.theta_deg.x=1")
    assert res.returncode == 2 and "not a block" in res.stderr


def test_missing_case_file():
    res = run_cli("validate", "no/such/case.yaml")
    assert res.returncode == 2 and "does not exist" in res.stderr


# Malformed values that the schema alone would let through: each must stop `validate` and `run` with
# exit 2 and the key path before any solve. (description, case text, words the message must contain)
STRICT = [
    ("length inf", GOOD.replace("length: 1000.0", "length: .inf"), ["chute.length", "not a finite number", "line 3"]),
    ("height inf", GOOD.replace("height: 25.0", "height: .inf"), ["inlet.height", "not a finite number"]),
    ("mean velocity inf", GOOD.replace("mean: 5.0", "mean: .inf"), ["inlet.velocity.mean", "not a finite number"]),
    ("mu_m inf", GOOD.replace("material: {density_ratio: 2.0}", "material: {density_ratio: 2.0, mu_m: .inf}"),
     ["material.mu_m", "not a finite number"]),
    ("c nan", GOOD.replace("material: {density_ratio: 2.0}", "material: {density_ratio: 2.0, c: .nan}"),
     ["material.c", "not a finite number"]),
    ("theta minus inf", GOOD.replace("theta_deg: 25.0", "theta_deg: -.inf"),
     ["chute.theta_deg", "not a finite number"]),
    ("overflow to inf", GOOD.replace("nx: 10, nxi: 5", "nx: 10, nxi: 5, rtol: 1e400"),
     ["numerics.rtol", "not a finite"]),
    ("top key twice", GOOD + "chute: {theta_deg: 26.0}\n", ["key 'chute' is given twice", "lines 3 and 10"]),
    ("nested key twice", GOOD.replace("height: 25.0", "height: 25.0\n  height: 20.0"),
     ["key 'inlet.height' is given twice", "lines 6 and 7"]),
    ("key twice in a flow mapping", GOOD.replace("theta_deg: 25.0,", "theta_deg: 25.0, theta_deg: 26.0,"),
     ["key 'chute.theta_deg' is given twice"]),
    ("string for a number", GOOD.replace("theta_deg: 25.0", 'theta_deg: "25"'),
     ["chute.theta_deg = '25' (a string)", "valid number", "without quotes"]),
    ("string for an integer", GOOD.replace("nx: 10", "nx: '10'"), ["numerics.nx = '10' (a string)", "valid integer"]),
    ("number for a string", GOOD.replace("name: t", "name: 2025"),
     ["name = 2025 (an integer)", "valid string", "quote"]),
    ("boolean for a string", GOOD.replace("name: t", "name: yes"), ["name = True (a boolean)", "quote"]),
    ("string for a boolean", GOOD.replace("nx: 10", "nx: 10, supg: 'false'"), ["numerics.supg = 'false' (a string)",
                                                                              "true or false"]),
    ("number for a boolean", GOOD.replace("nx: 10", "nx: 10, supg: 1"), ["numerics.supg = 1 (an integer)", "boolean"]),
    ("number for a choice", GOOD.replace("scene: coupled", "scene: 3"), ["scene = 3 (an integer)", "'coupled'"]),
    ("decimal for an integer", GOOD.replace("nx: 10", "nx: 10.0"), ["numerics.nx = 10.0", "whole number"]),
    ("empty file", "", ["is empty", "not taken as the default case"]),
    ("only comments", "# a case\n", ["is empty"]),
    ("empty block", GOOD.replace("chute: {theta_deg: 25.0, length: 1000.0}", "chute:"), ["chute", "block is empty"]),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("label,text,words", STRICT, ids=[s[0] for s in STRICT])
def test_malformed_value_stops_before_any_solve(tmp_path, command, label, text, words):
    out = tmp_path / "out"
    extra = ["--out", out] if command == "run" else []
    res = run_cli(command, _write(tmp_path, text), *extra)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout and not out.exists()
    msg = " ".join(res.stderr.split())
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


@pytest.mark.parametrize("override,words", [
    ("chute.length=.inf", ["--set 'chute.length=.inf'", "chute.length = .inf", "not a finite number"]),
    ("inlet.height=.nan", ["inlet.height = .nan", "not a finite number"]),
    ("chute={theta_deg: 25, theta_deg: 26}", ["key 'chute.theta_deg' is given twice"]),
    ("chute.theta_deg='25'", ["chute.theta_deg = '25' (a string)"]),
    ("name=123", ["name = 123 (an integer)", "quote"]),
])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_malformed_override_stops_before_any_solve(tmp_path, command, override, words):
    out = tmp_path / "out"
    extra = ["--out", out] if command == "run" else []
    res = run_cli(command, _write(tmp_path, GOOD), "--set", override, *extra)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and not out.exists()
    msg = " ".join(res.stderr.split())
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


def test_strict_types_keep_what_is_well_formed(tmp_path):
    """An integer for a float, exponent floats without a dot (YAML 1.2: 1e-7 is a number, PyYAML's 1.1
    reads a string) and an explicit empty mapping stay valid."""
    text = GOOD.replace("theta_deg: 25.0", "theta_deg: 25").replace("nx: 10", "nx: 10, rtol: 1e-7, newton_rtol: 2E-11")
    case = load_case(_write(tmp_path, text), ["chute.length=5e2"])
    assert case.chute.theta_deg == 25.0 and isinstance(case.chute.theta_deg, float)
    assert case.numerics.rtol == 1e-7 and case.numerics.newton_rtol == 2e-11 and case.chute.length == 500.0
    assert load_case(_write(tmp_path, "{}\n", "empty_mapping.yaml")) == Case()
