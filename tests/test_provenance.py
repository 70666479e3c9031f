"""The provenance block: versions, commit, command line and start time of a run."""

import json
import platform
import re
import subprocess
from datetime import UTC, datetime, timedelta, timezone

import numpy
import scipy
from conftest import ROOT

import chutefem
from chutefem.provenance import git_state, provenance, read_table_note, table_note, write_table


def test_provenance_names_the_versions_the_command_and_the_start():
    started = datetime(2026, 3, 4, 5, 6, 7, tzinfo=timezone(timedelta(hours=2)))
    p = provenance(2, ["chutefem", "run", "cases/default.yaml"], started)
    assert json.loads(json.dumps(p)) == p
    assert p["chutefem"] == chutefem.__version__
    assert p["numpy"] == numpy.__version__ and p["scipy"] == scipy.__version__
    assert p["python"] == platform.python_version()
    assert re.fullmatch(r"0\.11\.\d.*", p["dolfinx"]) and re.fullmatch(r"3\.\d+\.\d+.*", p["petsc"])
    assert p["mpi_ranks"] == 2 and p["command"] == ["chutefem", "run", "cases/default.yaml"]
    assert p["started_utc"] == "2026-03-04T03:06:07+00:00"
    assert datetime.fromisoformat(provenance(1)["started_utc"]).tzinfo == UTC


def test_petsc_version_is_the_loaded_library_when_there_is_one():
    import dolfinx_solver  # noqa: F401  (before petsc4py)
    from petsc4py import PETSc

    assert provenance(1)["petsc"] == ".".join(map(str, PETSc.Sys.getVersion()))


def test_commit_of_this_checkout():
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    state = git_state()
    if head.returncode != 0:  # an exported tree, not a checkout
        assert state == {"git_commit": None, "git_dirty": None}
    else:
        assert state["git_commit"] == head.stdout.strip() and isinstance(state["git_dirty"], bool)


def test_commit_and_dirty_flag_only_for_a_checkout_holding_the_package(tmp_path):
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "init.defaultBranch=main"]
    pkg = tmp_path / "repo" / "chutefem"
    pkg.mkdir(parents=True)
    (pkg / "x.py").write_text("a = 1\n")
    assert git_state(pkg) == {"git_commit": None, "git_dirty": None}  # not a checkout
    subprocess.run([*git, "init", "-q"], cwd=pkg.parent, check=True)
    subprocess.run([*git, "add", "."], cwd=pkg.parent, check=True)
    subprocess.run([*git, "commit", "-qm", "c"], cwd=pkg.parent, check=True)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=pkg.parent, capture_output=True, text=True).stdout.strip()
    assert git_state(pkg) == {"git_commit": head, "git_dirty": False}
    (pkg / "x.py").write_text("a = 2\n")
    assert git_state(pkg) == {"git_commit": head, "git_dirty": True}
    subprocess.run([*git, "checkout", "-q", "--", "."], cwd=pkg.parent, check=True)
    tables = pkg.parent / "docs" / "results"
    tables.mkdir(parents=True)
    (tables / "t.md").write_text("1\n")
    subprocess.run([*git, "add", "."], cwd=pkg.parent, check=True)
    subprocess.run([*git, "commit", "-qm", "t"], cwd=pkg.parent, check=True)
    (tables / "t.md").write_text("2\n")  # a script's own output, rewritten: not a change of the code
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=pkg.parent, capture_output=True, text=True).stdout.strip()
    assert git_state(pkg) == {"git_commit": head, "git_dirty": False}
    nested = pkg.parent / "venv" / "site" / "chutefem"  # installed inside another repository: not its commit
    nested.mkdir(parents=True)
    assert git_state(nested) == {"git_commit": None, "git_dirty": None}


def test_table_note_names_the_command_without_machine_paths():
    when = datetime(2026, 12, 1, 23, 30, tzinfo=timezone(timedelta(hours=-2)))
    note = table_note([str(ROOT / "benchmarks" / "x.py"), "--case", str(ROOT / "cases" / "default.yaml"),
                       "--ref", "/somewhere/else/ref_run", "--repeat", "3",
                       "--src", f"/somewhere/a,{ROOT / 'cases'}"], ROOT, when)
    assert note.startswith("Written by `python benchmarks/x.py --case cases/default.yaml --ref .../ref_run "
                           "--repeat 3 --src .../a,cases` on 2026-12-02 (UTC), chutefem ")
    assert str(ROOT) not in note and "/somewhere" not in note


def test_read_table_note_reads_back_what_table_note_writes():
    argv = [str(ROOT / "benchmarks" / "x.py"), "--repeat", "3"]
    m = read_table_note(table_note(argv, ROOT, datetime(2026, 12, 1, tzinfo=UTC)) + " Median of 3.")
    assert (m["script"], m["args"], m["date"]) == ("benchmarks/x.py", " --repeat 3", "2026-12-01")
    git = git_state()
    assert m["commit"] == (git["git_commit"][:10] if git["git_commit"] else None)
    assert bool(m["dirty"]) == bool(git["git_dirty"])
    assert read_table_note("| a | b |") is None


def test_write_table_puts_the_note_and_remark_above_the_rows(tmp_path):
    argv = [str(ROOT / "benchmarks" / "x.py"), "--repeat", "3"]
    rows = ["| a | b |", "|---|---|", "| 1 | 2 |"]
    path = tmp_path / "docs" / "results" / "x.md"  # the folder does not exist yet
    write_table(path, rows, argv, ROOT, "Median of 3.")
    note = table_note(argv, ROOT)
    assert path.read_text() == note + " Median of 3.\n\n| a | b |\n|---|---|\n| 1 | 2 |\n"
    write_table(path, rows[:2], argv, ROOT)
    assert path.read_text() == note + "\n\n| a | b |\n|---|---|\n"
