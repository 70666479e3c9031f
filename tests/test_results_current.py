"""Every table in docs/results is current: no older than the last commit that changed what it measures.

A table opens with the sentence chutefem.provenance.table_note writes: the command (the script
that wrote it), the date and the commit. The script names what its figures depend on in a
module-level ``MEASURES``: a tuple of repository paths (files or folders) for all its tables, or
a dict from a table's name (its file stem) to such a tuple. The table is current when its
commit is the last commit that changed any of those paths, or a descendant of it; otherwise
the code moved on after the table was made and the table must be regenerated (the failure
names the command). A table written from a tree with uncommitted changes, or outside a
checkout, is not traceable and fails too.
"""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import ROOT, require

RESULTS = ROOT / "docs" / "results"
TABLES = sorted(RESULTS.glob("*.md"))
# Tables of pages whose prose quotes their figures by hand (docs/benchmarks.md, docs/paper-figures.md),
# stale at the commit that introduced this test: regenerating them means rewriting that prose, which
# is those pages' work. Each is a strict xfail, so a table regenerated and current fails here until it
# leaves this set.
STALE_ELSEWHERE = {"equal_accuracy", "equal_accuracy_chute.theta_deg-29", "fem_bench", "marching_bench",
                   "paper_measurements", "sweep_bench", "sweep_bench_mono_theta_sweep",
                   "sweep_bench_rho2_theta_fT_grid"}
REGENERATE_ALL = "`make results` (Makefile)"
NOTE = re.compile(r"^Written by `python (?P<script>\S+)(?P<args>[^`]*)` on (?P<date>\d{4}-\d\d-\d\d) \(UTC\), "
                  r"chutefem \S+(?: at commit (?P<commit>[0-9a-f]{7,40})(?P<dirty> with uncommitted changes)?)?\.")


def provenance_of(table: Path) -> re.Match:
    m = NOTE.match(table.read_text())
    assert m, f"{table.relative_to(ROOT)} does not open with a provenance sentence (chutefem.provenance.table_note)"
    return m


def measures(script: Path, table: str) -> tuple[str, ...]:
    """The paths ``script``'s MEASURES names for the table ``table`` (read from its source, not imported)."""
    tree = ast.parse(script.read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "MEASURES" for t in node.targets):
            value = ast.literal_eval(node.value)
            paths = value[table] if isinstance(value, dict) else value
            assert paths, f"{script.name}: MEASURES names nothing for {table}"
            return tuple(paths)
    pytest.fail(f"{script.relative_to(ROOT)} has no module-level MEASURES naming the modules its tables measure",
                pytrace=False)


def git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


def test_every_table_has_a_script_that_names_what_it_measures():
    assert TABLES, "docs/results holds no table"
    for table in TABLES:
        script = ROOT / provenance_of(table)["script"]
        assert script.is_file(), f"{table.name}: its script {script.relative_to(ROOT)} does not exist"
        for path in measures(script, table.stem):
            assert (ROOT / path).exists(), f"{script.name}: MEASURES names {path}, which does not exist"


def known_stale(table: Path):
    """The pytest param of a table: a strict xfail when STALE_ELSEWHERE names it."""
    marks = [pytest.mark.xfail(strict=True, reason="stale; its page's prose is another issue's to rewrite")]
    return pytest.param(table, id=table.stem, marks=marks if table.stem in STALE_ELSEWHERE else [])


@pytest.mark.parametrize("table", [known_stale(t) for t in TABLES])
def test_table_is_no_older_than_the_code_it_measures(table):
    require(shutil.which("git") if (ROOT / ".git").exists() else None, "a git checkout", "git and ROOT/.git")
    m = provenance_of(table)
    command = f"python {m['script']}{m['args']}"
    assert m["commit"], f"{table.name} was written outside a git checkout: rerun `{command}` in one"
    assert not m["dirty"], (f"{table.name} was written from a tree with uncommitted changes: commit, then rerun "
                            f"`{command}`")
    full = git("rev-parse", "--verify", "--quiet", f"{m['commit']}^{{commit}}")
    assert full.returncode == 0, (f"{table.name} names commit {m['commit']}, which is not in this repository's "
                                  f"history (rebased away?): rerun `{command}`")
    paths = measures(ROOT / m["script"], table.stem)
    last = git("log", "-1", "--format=%H", "--", *paths).stdout.strip()
    assert last, f"no commit changed {paths}"
    current = git("merge-base", "--is-ancestor", last, full.stdout.strip()).returncode == 0
    changed = git("log", "--format=%h %s", f"{m['commit']}..HEAD", "--", *paths).stdout.strip().splitlines()
    assert current, (f"{table.name} was written at commit {m['commit']}, and what it measures ({', '.join(paths)}) "
                     f"changed since, last in {last[:10]} ({len(changed)} commits, e.g. {changed[:1]}): rerun "
                     f"`{command}` and commit the table ({REGENERATE_ALL} rewrites every table in order)")
