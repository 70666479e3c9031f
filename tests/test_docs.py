"""The documentation: the site builds with no warning, the generated pages are current, and the
repository points nowhere outside itself."""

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
