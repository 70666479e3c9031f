"""What every docs/results table measures, as it was when the table was written: docs/results/measured.json.

A table opens with the sentence chutefem.provenance.table_note writes: the script that wrote it, the
date and the commit. The script names what its figures depend on in a module-level ``MEASURES``: a
tuple of repository paths (files or folders) for all its tables, or a dict from a table's name (its
file stem) to such a tuple; "@case" stands for CASE, what every table's figures depend on. This
writes, for every table, its commit and the git object id of each of those paths at that commit.
tests/test_results_current.py compares them with the object ids at HEAD: a table is current while
nothing it measures has changed since it was written, which the test can tell in any clone, a
shallow one too (it needs no commit but HEAD). `make results` runs this last; run it after
regenerating a table by hand.

    python benchmarks/results_manifest.py
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from chutefem.provenance import read_table_note  # the checkout's, as the scripts import it

RESULTS = ROOT / "docs" / "results"
MANIFEST = RESULTS / "measured.json"
# what turns a case file into the model both solvers solve: the case files, the schema and its CSV
# tables, the grids, the model; every script's MEASURES names it as "@case"
CASE = ("cases", "chutefem/schema.py", "chutefem/tables.py", "chutefem/case_model.py", "chutefem/grids.py",
        "chutefem/model")
GROUPS = {"@case": CASE}


def tables() -> list[Path]:
    return sorted(RESULTS.glob("*.md"))


def provenance_of(table: Path):
    """The table's provenance sentence (script, args, date, commit, dirty), or None without one."""
    return read_table_note(table.read_text())


def measures(script: Path, table: str) -> tuple[str, ...] | None:
    """The paths ``script``'s MEASURES names for the table ``table`` (read from its source, not
    imported: a script may need what a test run does not); None when it has no MEASURES."""
    for node in ast.parse(script.read_text()).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "MEASURES" for t in node.targets):
            value = ast.literal_eval(node.value)
            named = value.get(table, ()) if isinstance(value, dict) else value
            return tuple(dict.fromkeys(p for name in named for p in GROUPS.get(name, (name,))))
    return None


def git(*args: str, root: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True)


def object_ids(rev: str, paths: tuple[str, ...], root: Path = ROOT) -> dict[str, str | None]:
    """The git object id (blob or tree) of each path at ``rev``; None for a path that does not exist there."""
    out = {}
    for path in paths:
        res = git("rev-parse", "--verify", "--quiet", f"{rev}:{path}", root=root)
        out[path] = res.stdout.strip() if res.returncode == 0 else None
    return out


def entry(table: Path) -> dict:
    """The manifest's entry of one table; SystemExit naming the table when it cannot be traced."""
    m = provenance_of(table)
    name = table.relative_to(ROOT)
    if not m or not m["commit"] or m["dirty"]:
        raise SystemExit(f"{name}: no provenance sentence naming a clean commit; rerun its script from a "
                         "committed tree")
    commit = git("rev-parse", "--verify", "--quiet", f"{m['commit']}^{{commit}}").stdout.strip()
    if not commit:
        raise SystemExit(f"{name}: its commit {m['commit']} is not in this clone's history")
    paths = measures(ROOT / m["script"], table.stem)
    if not paths:
        raise SystemExit(f"{name}: its script {m['script']} names nothing it measures (MEASURES)")
    return {"script": m["script"], "commit": commit, "measures": object_ids(commit, paths)}


def main() -> None:
    manifest = {t.name: entry(t) for t in tables()}
    MANIFEST.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    print(f"wrote {MANIFEST.relative_to(ROOT)} ({len(manifest)} tables)")


if __name__ == "__main__":
    sys.exit(main())
