"""Every command that writes writes only the folder (or file) it names, and replaces nothing there
without --force.

Each command runs in a folder that already holds a finished `chutefem run` of the same case (FEM and
marching, in their default folders). Its first run may add files under its own output only (checked
against a snapshot of every file's size and mtime); the same command again exits 2 naming --force and
changes nothing; with --force it succeeds. The default names carry the --set overrides
(runs/folder.variant_name), so the runs beside them are never the command's."""

import csv
import shutil

import pytest
import yaml
from conftest import CASES, ROOT, cli_sets, run_cli

from chutefem.loading import load_case, override_keys
from chutefem.runs.folder import variant_name

SETS = ["chute.length=100", "numerics.nx=20", "numerics.nxi=5"]
SMALL = cli_sets(SETS)
FLOW = CASES / "flow.yaml"
VARIANT = variant_name(load_case(FLOW, SETS), override_keys(SETS))
CASE_DIR = "runs/flow_theta29"


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    """A folder holding `chutefem run` results of the small flow case: fem and marching."""
    root = tmp_path_factory.mktemp("cwd")
    for method in ("fem", "marching"):
        res = run_cli("run", FLOW, *SMALL, "--method", method, cwd=root, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
    assert {p.name for p in (root / CASE_DIR).iterdir()} == {f"fem__{VARIANT}", f"marching__{VARIANT}"}
    return root


def snapshot(root):
    return {p.relative_to(root): (p.stat().st_mtime_ns, p.stat().st_size) for p in root.rglob("*") if p.is_file()}


def _sweep_file(root):
    p = root / "inputs" / "sweep.yaml"
    p.parent.mkdir(exist_ok=True)
    p.write_text(yaml.safe_dump({"name": "tiny", "base": str(FLOW), "method": "marching",
                                 "set": {"chute.length": 100.0, "numerics.nxi": 5},
                                 "grid": {"chute.theta_deg": [27.0, 29.0]}}))
    return p


def _calibration_data(root):
    """h at four stations of the prepared FEM run: the fit starts at its optimum."""
    with open(root / CASE_DIR / f"fem__{VARIANT}" / "profiles.csv") as fh:
        rows = list(csv.DictReader(fh))
    p = root / "inputs" / "data.csv"
    p.parent.mkdir(exist_ok=True)
    picks = [rows[i] for i in (5, 10, 15, 20)]
    p.write_text("quantity,x,value\n" + "".join(f"h,{r['x']},{r['h']}\n" for r in picks))
    return p


# command -> (arguments given the prepared folder, the one output it names, relative to it)
COMMANDS = {
    "run": (lambda r: ["run", FLOW, *SMALL, "--method", "baseline"], f"{CASE_DIR}/baseline__{VARIANT}"),
    "limit": (lambda r: ["limit", FLOW, *SMALL], f"{CASE_DIR}/limit__{VARIANT}"),
    "mesh": (lambda r: ["mesh", FLOW, *SMALL], f"meshes/flow_theta29__{VARIANT}.msh"),
    "compare": (lambda r: ["compare", FLOW, *SMALL], f"{CASE_DIR}/compare__{VARIANT}"),
    "study": (lambda r: ["study", FLOW, *SMALL, "--methods", "marching", "--levels", "2", "--reference-nxi", "20"],
              f"{CASE_DIR}/study__{VARIANT}"),
    "sweep": (lambda r: ["sweep", _sweep_file(r)], "runs/sweeps/tiny"),
    "sensitivity": (lambda r: ["sensitivity", FLOW, *SMALL, "--wrt", "chute.theta_deg"],
                    f"{CASE_DIR}/sensitivity__{VARIANT}"),
    "calibrate": (lambda r: ["calibrate", FLOW, *SMALL, "--data", _calibration_data(r), "--fit", "material.I0"],
                  f"{CASE_DIR}/calibration__{VARIANT}"),
    "plot": (lambda r: ["plot", r / CASE_DIR / f"fem__{VARIANT}"], f"{CASE_DIR}/fem__{VARIANT}/overview.png"),
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_command_writes_only_what_it_names_and_replaces_nothing_without_force(prepared, tmp_path, command):
    root = tmp_path / "cwd"
    shutil.copytree(prepared, root)
    make_args, named = COMMANDS[command]
    args = make_args(root)  # inputs are written before the snapshot
    before = snapshot(root)
    res = run_cli(*args, cwd=root, timeout=600)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    target = root / named
    assert target.exists(), (named, sorted(str(p) for p in snapshot(root)))
    after = snapshot(root)
    changed = {p for p in after if before.get(p) != after[p]} | (set(before) - set(after))
    outside = sorted(str(p) for p in changed if not (root / p).is_relative_to(target))
    assert not outside, f"{command} wrote outside {named}: {outside}"
    assert {p for p in before if before[p] != after.get(p)} <= {p for p in before if (root / p).is_relative_to(target)}

    res = run_cli(*args, cwd=root, timeout=600)  # again: refused before any work, nothing touched
    assert res.returncode == 2, res.stdout[-2000:] + res.stderr[-2000:]
    assert "--force" in res.stderr and "Traceback" not in res.stderr
    assert snapshot(root) == after

    res = run_cli(*args, "--force", cwd=root, timeout=600)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    final = snapshot(root)
    assert {p for p in final if after.get(p) != final[p]} | (set(after) - set(final)) <= {
        p for p in set(final) | set(after) if (root / p).is_relative_to(target)}


def test_a_set_override_gets_its_own_stable_folder(prepared, tmp_path):
    """The same overrides (in any order, 29 or 29.0) find the same folder; another value another one."""
    root = tmp_path / "cwd"
    shutil.copytree(prepared, root)
    res = run_cli("run", FLOW, *SMALL, "--method", "marching", cwd=root)
    assert res.returncode == 2 and f"marching__{VARIANT}" in res.stderr  # the prepared run's own folder
    reordered = ["--set", "numerics.nxi=5", "--set", "numerics.nx=20", "--set", "chute.length=100.0"]
    res = run_cli("run", FLOW, *reordered, "--method", "marching", cwd=root)
    assert res.returncode == 2 and f"marching__{VARIANT}" in res.stderr
    res = run_cli("run", FLOW, *SMALL, "--set", "chute.theta_deg=28", "--method", "marching", cwd=root)
    assert res.returncode == 0, res.stderr
    made = [p.name for p in (root / CASE_DIR).iterdir() if p.name.startswith("marching__") and VARIANT not in p.name]
    assert len(made) == 1 and made[0].startswith("marching__length-100__theta_deg-28__nx-20__nxi-5_")
    assert str(ROOT) not in made[0]
