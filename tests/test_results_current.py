"""Every table in docs/results is current: nothing it measures has changed since it was written.

A table opens with the sentence chutefem.provenance.table_note writes: the command (the script
that wrote it), the date and the commit. The script names what its figures depend on in a
module-level ``MEASURES`` (benchmarks/results_manifest.py reads it). docs/results/measured.json
holds, for every table, its commit and the git object id of each measured path at that commit;
the table is current while each path's object id at HEAD is the same. Otherwise the code moved
on after the table was made and the table must be regenerated (the failure names the paths and
the command). A table written from a tree with uncommitted changes, or outside a checkout, is not
traceable and fails too. Only HEAD's tree is read, so a shallow clone checks as a full one does.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT, require

sys.path.insert(0, str(ROOT / "benchmarks"))
from results_manifest import CASE, MANIFEST, measures, object_ids, provenance_of, tables

TABLES = tables()
# Tables of pages whose prose quotes their figures by hand (docs/benchmarks.md, docs/paper-figures.md),
# stale at the commit that introduced this test: regenerating them means rewriting that prose, which
# is those pages' work. Each is a strict xfail, so a table regenerated and current fails here until it
# leaves this set.
STALE_ELSEWHERE = {"equal_accuracy", "equal_accuracy_chute.theta_deg-29", "fem_bench", "marching_bench",
                   "paper_measurements", "sweep_bench", "sweep_bench_mono_theta_sweep",
                   "sweep_bench_rho2_theta_fT_grid"}
REGENERATE_ALL = "`make results` (Makefile)"
REMANIFEST = "python benchmarks/results_manifest.py"


def test_every_table_has_a_script_that_names_what_it_measures():
    assert TABLES, "docs/results holds no table"
    for table in TABLES:
        m = provenance_of(table)
        assert m, f"{table.relative_to(ROOT)} does not open with a provenance sentence (chutefem.provenance.table_note)"
        script = ROOT / m["script"]
        assert script.is_file(), f"{table.name}: its script {script.relative_to(ROOT)} does not exist"
        paths = measures(script, table.stem)
        assert paths, f"{script.relative_to(ROOT)} names nothing {table.stem} measures (a module-level MEASURES)"
        for path in paths:
            assert (ROOT / path).exists(), f"{script.name}: MEASURES names {path}, which does not exist"


def test_a_group_in_measures_stands_for_its_paths():
    """"@case" in a script's MEASURES stands for every path of results_manifest.CASE, once each."""
    paths = measures(ROOT / "benchmarks" / "stiff_matrix.py", "stiff_matrix")
    assert "@case" not in paths and set(CASE) <= set(paths) and len(paths) == len(set(paths))


def known_stale(table):
    """The pytest param of a table: a strict xfail when STALE_ELSEWHERE names it."""
    marks = [pytest.mark.xfail(strict=True, reason="stale; its page's prose is another issue's to rewrite")]
    return pytest.param(table, id=table.stem, marks=marks if table.stem in STALE_ELSEWHERE else [])


@pytest.fixture(scope="module")
def manifest() -> dict:
    require(shutil.which("git") if (ROOT / ".git").exists() else None, "a git checkout", "git and ROOT/.git")
    assert MANIFEST.is_file(), f"{MANIFEST.relative_to(ROOT)} is missing: run {REMANIFEST}"
    return json.loads(MANIFEST.read_text())


@pytest.mark.parametrize("table", [known_stale(t) for t in TABLES])
def test_table_is_no_older_than_the_code_it_measures(table, manifest):
    m = provenance_of(table)
    assert m, f"{table.name} does not open with a provenance sentence"
    command = f"python {m['script']}{m['args']}"
    assert m["commit"], f"{table.name} was written outside a git checkout: rerun `{command}` in one"
    assert not m["dirty"], (f"{table.name} was written from a tree with uncommitted changes: commit, then rerun "
                            f"`{command}`")
    paths = measures(ROOT / m["script"], table.stem)
    entry = manifest.get(table.name)
    assert entry and entry["commit"].startswith(m["commit"]) and sorted(entry["measures"]) == sorted(paths), (
        f"{MANIFEST.name} does not record {table.name} as written at {m['commit']} measuring {paths}: "
        f"run {REMANIFEST}")
    now = object_ids("HEAD", paths)
    changed = [p for p in paths if now[p] != entry["measures"][p]]
    assert not changed, (f"{table.name} was written at commit {m['commit']}, and what it measures changed since "
                         f"({', '.join(changed)}): rerun `{command}`, commit the table and run {REMANIFEST} "
                         f"({REGENERATE_ALL} rewrites every table in order)")


def test_a_change_to_a_measured_path_is_seen_and_one_elsewhere_is_not(tmp_path):
    """The comparison itself: a commit that changes a measured file changes its object id at HEAD (the
    table would be stale), and so does one that changes a file inside a measured folder; a commit
    elsewhere changes neither."""
    require(shutil.which("git"), "git", "on PATH")
    run = lambda *a: subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *a], cwd=tmp_path,
                                    check=True, capture_output=True)
    run("init", "-q")
    (tmp_path / "pkg").mkdir()
    for name in ("pkg/solver.py", "model.py", "docs.md"):
        (tmp_path / name).write_text("one\n")
    run("add", "-A")
    run("commit", "-qm", "first")
    paths = ("pkg", "model.py")
    written = object_ids("HEAD", paths, root=tmp_path)
    assert all(written.values())
    (tmp_path / "docs.md").write_text("two\n")
    run("commit", "-qam", "elsewhere")
    assert object_ids("HEAD", paths, root=tmp_path) == written
    (tmp_path / "pkg" / "solver.py").write_text("two\n")
    run("commit", "-qam", "the solver")
    now = object_ids("HEAD", paths, root=tmp_path)
    assert now["pkg"] != written["pkg"] and now["model.py"] == written["model.py"]
    (tmp_path / "model.py").unlink()
    run("commit", "-qam", "removed")
    assert object_ids("HEAD", paths, root=tmp_path)["model.py"] is None
