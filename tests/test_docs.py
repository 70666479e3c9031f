"""The documentation: the site builds with no warning, the generated pages are current, and the
repository points nowhere outside itself."""

import bisect
import re
import shutil
import subprocess
import sys

from conftest import ROOT, require

from chutefem.casedoc import case_reference


def test_case_reference_is_the_schema():
    committed = (ROOT / "docs" / "case-reference.md").read_text()
    assert committed == case_reference(), (
        "docs/case-reference.md differs from the case schema: run `make reference` and commit the page")


def test_case_reference_lists_every_key():
    text = case_reference()
    for path in ("name", "scene", "chute.theta_deg", "material.density_ratio", "inlet.velocity.file",
                 "inlet.concentration.value", "flow.slip_fraction", "model.transport", "numerics.shear_rate_floor"):
        assert f"| `{path}` |" in text, path


def test_docs_site_builds_without_warnings(tmp_path):
    """mkdocs --strict turns every warning (a broken link or anchor, a page missing from the nav, a missing
    included table) into a failure."""
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "WARNING" not in res.stdout + res.stderr
    assert (tmp_path / "site" / "model.html").is_file()


def test_readme_is_the_front_door():
    text = (ROOT / "README.md").read_text()
    lines = text.splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; the detail belongs in docs/"
    block = re.search(r"^```[^\n]*\n(.*?)^```", text, re.S | re.M).group(1).splitlines()
    assert block[0].startswith("make run") and block[1].startswith("make test")  # .ci/run reads the second line
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not target.startswith(("http://", "https://")):
            assert (ROOT / target).exists(), f"README links to {target}, which does not exist"


def test_no_tracked_file_points_outside_the_repository():
    git = require(shutil.which("git") if (ROOT / ".git").exists() else None, "a git checkout", "git and ROOT/.git")
    # the patterns are assembled so that this file does not match itself
    patterns = ["/" + "tmp/", "/" + "root/", "/" + "home/", "/" + "work/", r"\.\./" + "shared"]
    cmd = [git, "grep", "-n", *[a for p in patterns for a in ("-e", p)]]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 1 and not res.stdout, f"tracked files with machine paths:\n{res.stdout}"


# The reference pages speak in the present tense; history (commits, issues, dates) lives in
# docs/design-notes.md and CHANGELOG.md. Pages still being rewritten into reference form are
# exempt until they are: drop each from REWRITE_PENDING when it carries no history any more.
HISTORY_PAGE = "design-notes.md"
REWRITE_PENDING: set[str] = set()
ISSUE = re.compile(r"\bissues?\s+#?\d+\b|(?<![\w&/])#\d+(?![\w-])", re.I)
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")
HEX = re.compile(r"\b[0-9a-f]{7,40}\b")


def reference_pages():
    """README.md and every docs/*.md but the history page (docs/results/ holds the scripts' tables,
    whose provenance lines name the commit they were made at: not pages)."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    return [p for p in pages if p.name != HISTORY_PAGE and p.name not in REWRITE_PENDING]


def history_in(text: str, commits: list[str]) -> list[str]:
    """Issue numbers, ISO dates and abbreviated hashes of ``commits`` (sorted) found in ``text``."""
    found = [m.group(0) for m in ISSUE.finditer(text)] + DATE.findall(text)
    for token in HEX.findall(text):
        i = bisect.bisect_left(commits, token)
        if i < len(commits) and commits[i].startswith(token):
            found.append(token)
    return found


def repository_commits() -> list[str]:
    git = require(shutil.which("git") if (ROOT / ".git").exists() else None, "a git checkout", "git and ROOT/.git")
    res = subprocess.run([git, "rev-list", "--all"], cwd=ROOT, capture_output=True, text=True, check=True)
    return sorted(res.stdout.split())


def test_history_detector_finds_what_it_must():
    commits = repository_commits()
    some = commits[len(commits) // 2]
    text = f"measured in issue 14 (#19) on 2026-12-17 at {some[:7]}, then {some[:10]}"
    assert history_in(text, commits) == ["issue 14", "#19", "2026-12-17", some[:7], some[:10]]
    clean = ("mat_mumps_icntl_14: 200, [Benchmarks](benchmarks.md#2-ranks), [x](#2-ranks), "
             "`#` comments, mu_s 0.36713592501698417, &#35;, 1000 x 100, nξ = 50, 8e-15")
    assert history_in(clean, commits) == []


def test_reference_pages_carry_no_history():
    commits = repository_commits()
    hits = {p.relative_to(ROOT).as_posix(): history_in(p.read_text(), commits) for p in reference_pages()}
    bad = {page: found for page, found in hits.items() if found}
    assert not bad, ("reference pages with issue numbers, dates or commit hashes (history belongs in "
                     f"docs/{HISTORY_PAGE} and CHANGELOG.md): {bad}")
