"""The commands as a user runs them: outputs, exit codes, no overwrite."""

import json
import math

import pytest
from conftest import CASES, run_cli


def test_limit_theta29_r1_h_inf_matches_closed_form(tmp_path):
    out = tmp_path / "lim"
    res = run_cli("limit", "--set", "scene=flow", "--set", "chute.theta_deg=29", "--out", out)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    th = math.radians(29.0)
    mu_s, mu_m = math.tan(math.radians(20.16)), math.tan(math.radians(37.65))
    I = 0.434 * (math.tan(th) - mu_s) / (mu_m - math.tan(th))
    h_closed = (0.58 * 5 * 25 / (0.4 * 0.58 * I * math.sqrt(math.cos(th) * 0.58))) ** 0.4
    assert s["h_inf"] == pytest.approx(h_closed, rel=1e-12)  # measured: identical (the CLI rounds nothing)
    for key in ("I_star", "h_inf", "v_inf", "u_surface"):
        assert key in s
    assert (out / "profiles.csv").read_text().startswith("y,xi,u,P,gamma_dot")


def test_limit_binary_writes_dycom(tmp_path):
    out = tmp_path / "lim"
    res = run_cli("limit", CASES / "default.yaml", "--out", out)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["dycom_inf"] > 0 and 0 < s["f_base"] < 1
    header = (out / "profiles.csv").read_text().splitlines()[0].split(",")
    assert "f" in header and "gamma_dot" in header and "gd" not in header  # the field file's names


@pytest.mark.parametrize("theta", [19, 38])
def test_limit_outside_window_fails_with_window_message(tmp_path, theta):
    res = run_cli("limit", CASES / "flow.yaml", "--set", f"chute.theta_deg={theta}", "--out", tmp_path / "x")
    assert res.returncode != 0
    assert "flowing window" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "x").exists()


def test_existing_output_is_not_overwritten_without_force(tmp_path):
    out = tmp_path / "lim"
    assert run_cli("limit", CASES / "flow.yaml", "--out", out).returncode == 0
    res = run_cli("limit", CASES / "flow.yaml", "--out", out)
    assert res.returncode == 2 and "--force" in res.stderr
    assert run_cli("limit", CASES / "flow.yaml", "--out", out, "--force").returncode == 0


def test_output_path_that_is_a_file(tmp_path):
    (tmp_path / "file").write_text("x")
    res = run_cli("limit", CASES / "flow.yaml", "--out", tmp_path / "file" / "sub")
    assert res.returncode == 2 and "is a file" in res.stderr


def test_unknown_method_is_an_input_error(tmp_path):
    res = run_cli("run", CASES / "flow.yaml", "--method", "magic", "--out", tmp_path / "x")
    assert res.returncode == 2 and "magic" in res.stderr and "Traceback" not in res.stderr


def test_method_paper_is_refused_with_a_hint(tmp_path):
    res = run_cli("run", CASES / "flow.yaml", "--method", "paper", "--out", tmp_path / "x")
    assert res.returncode == 2 and "--method baseline" in res.stderr and "Traceback" not in res.stderr
    assert len(" ".join(res.stderr.split())) < 200 and not (tmp_path / "x").exists()


def test_python_dash_m_and_version():
    import subprocess
    import sys

    import chutefem

    res = subprocess.run([sys.executable, "-m", "chutefem", "--version"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == f"chutefem {chutefem.__version__}"
    res = run_cli("--help")
    assert res.returncode == 0 and "validate" in res.stdout


def test_help_follows_the_conventions():
    """-h as --help, the choices of --method and --mode listed, flags without a type label, no
    default shown where there is none."""
    for args in (("-h",), ("run", "-h"), ("run", "--help")):
        res = run_cli(*args)
        assert res.returncode == 0 and res.stdout.startswith("Usage: chutefem"), args
    run_help = " ".join(run_cli("run", "-h").stdout.split())
    assert "--method [fem|marching|baseline]" in run_help and "[default: fem]" in run_help
    assert "--set KEY=VALUE" in run_help and "--out DIR" in run_help
    assert "--mode [auto|forward|adjoint]" in " ".join(run_cli("sensitivity", "-h").stdout.split())
    for command in ("run", "compare", "sweep", "study", "limit", "mesh", "plot", "sensitivity", "calibrate"):
        text = run_cli(command, "-h").stdout
        assert "<bool>" not in text and "<list[str]>" not in text and "[default: None]" not in text, command
        assert "--force" in text, command


def test_limit_names_each_quantity_with_its_unit(tmp_path):
    res = run_cli("limit", CASES / "default.yaml", "--out", tmp_path / "lim")
    assert res.returncode == 0, res.stderr
    lines = {ln.split()[0]: ln for ln in res.stdout.splitlines() if " = " in ln}
    assert set(lines) >= {"I_star", "h_inf", "v_inf", "u_surface", "Q", "dycom_inf", "f_base"}
    assert lines["h_inf"].rstrip().endswith("d                  layer thickness")
    assert "sqrt(g d)" in lines["v_inf"] and "depth-averaged velocity" in lines["v_inf"]
    assert "rho_L d sqrt(g d)" in lines["Q"] and "heavy fraction at the base" in lines["f_base"]


def _message(res):
    return " ".join(res.stderr.split())


def test_oversized_and_malformed_case_files_are_refused_with_the_cause(tmp_path):
    """Each: exit 2, one paragraph naming the key or line, no traceback, no folder, within a second of
    reading (a 2 MB file is refused before parsing)."""
    big = tmp_path / "big.yaml"
    big.write_text("name: big\nchute:\n  length: " + "9" * 2_000_000 + "\n")
    long_int = tmp_path / "long_int.yaml"
    long_int.write_text("name: x\nscene: flow\nchute:\n  length: " + "9" * 900_000 + "\n")
    far = tmp_path / "far.yaml"
    far.write_text("name: x\nscene: flow\nchute:\n  length: 1e30\n")
    long_name = tmp_path / "long_name.yaml"
    long_name.write_text("name: " + "a" * 900_000 + "\n")
    as_list = tmp_path / "as_list.yaml"
    as_list.write_text("name: ml\nmaterial:\n  - density_ratio: 2\n")
    nested = tmp_path / "nested.yaml"
    nested.write_text("name: nl\ninlet:\n  velocity: [1, 2]\n")
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes(b"name: x\nscene: flow\nchute:\n  theta_deg: 25 # caf\xe9\n")
    expect = {
        big: "is 2.0 MB; case and sweep files are at most 1 MB",
        long_int: "chute.length = 9999999999",
        far: "chute.length = 1e+30 (a decimal number): Input should be less than or equal to 10000000",
        long_name: "(900002 characters)",
        as_list: "'material' must be a block of keys (a YAML mapping",
        nested: "'inlet.velocity' must be a block of keys",
        latin1: "is not UTF-8 text: byte 0xe9 at line 4, column 22",
    }
    for path, words in expect.items():
        res = run_cli("run", path, "--out", tmp_path / "o")
        assert res.returncode == 2 and "Traceback" not in res.stderr and "internal error" not in res.stderr, path
        assert words in _message(res), (path, res.stderr[:500])
        assert len(res.stderr) < 1000, (path, len(res.stderr))  # echoed values are cut
    assert "not a finite number" in _message(run_cli("validate", long_int))
    assert not (tmp_path / "o").exists()


def test_an_unreadable_mesh_file_is_exit_2_naming_it(tmp_path):
    for name, content in (("garbage.msh", b"garbage\x00\x01 not a mesh\n"), ("binary.msh", bytes(range(256)) * 8),
                          ("truncated.msh", b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 2\n")):
        mesh = tmp_path / name
        mesh.write_bytes(content)
        res = run_cli("run", CASES / "flow.yaml", "--set", f"numerics.mesh={mesh}", "--out", tmp_path / "o")
        assert res.returncode == 2, (name, res.stdout, res.stderr)
        msg = _message(res)
        assert f"numerics.mesh = {mesh}: the file cannot be read as a gmsh mesh" in msg, msg
        assert "Traceback" not in res.stderr and not res.stdout.strip(), name  # meshio's own prints suppressed


def test_plot_refuses_what_it_cannot_draw_or_would_replace(tmp_path):
    res = run_cli("plot", tmp_path / "nothing")
    assert res.returncode == 2 and "has no summary.json" in _message(res) and "Traceback" not in res.stderr
    run = tmp_path / "run"
    assert run_cli("run", CASES / "flow.yaml", "--method", "marching", "--set", "chute.length=100",
                   "--set", "numerics.nxi=5", "--out", run).returncode == 0
    res = run_cli("plot", run, run)
    assert res.returncode == 2 and "need --out FILE.png" in _message(res)
    res = run_cli("plot", tmp_path)
    assert res.returncode == 2 and f"the runs in it are {run}" in _message(res)
    assert run_cli("plot", run).returncode == 0 and (run / "overview.png").is_file()
    res = run_cli("plot", run, run, "--out", tmp_path / "two.png")
    assert res.returncode == 0 and (tmp_path / "two.png").read_bytes()[:4] == b"\x89PNG"
    res = run_cli("plot", run, "--out", tmp_path / "fig.txt")
    assert res.returncode == 2 and ".png" in res.stderr
