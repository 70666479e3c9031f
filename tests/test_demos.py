"""The demos (demos/*.py): each runs at the test suite's small size as a user runs it, from a folder that
holds a copy of cases/, and writes its figures and nothing else; each is written against the public API;
and its rendered page (docs/demos/, written by `make demos`) is that of the script as it stands."""

import ast
import os
import re
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "demos"))

import render

DEMOS = ROOT / "demos"
PNG = b"\x89PNG\r\n\x1a\n"
# the public API a demo may import: the package's lazy names, its errors, and parameters.with_values (docs/api.md)
PUBLIC_MODULES = {"chutefem", "chutefem.errors", "chutefem.parameters"}


def page_figures(name: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", (render.PAGES / f"{name}.md").read_text())


def test_every_demo_script_is_listed():
    scripts = sorted(p.stem for p in DEMOS.glob("*.py") if p.name != "render.py")
    assert scripts == sorted(render.DEMOS), "a demo in demos/ that render.DEMOS (and mkdocs.yml's nav) does not list"


@pytest.mark.parametrize("name", render.DEMOS)
def test_demo_runs_at_small_size(name, tmp_path):
    shutil.copytree(ROOT / "cases", tmp_path / "cases")
    env = {**os.environ, "CHUTEFEM_DEMO_SIZE": "small", "MPLBACKEND": "Agg"}
    env.pop("CHUTEFEM_DEBUG", None)
    res = subprocess.run([sys.executable, str(DEMOS / f"{name}.py")], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    # render.py refuses a cell that writes to stderr: a warning here would break `make demos`
    assert res.stderr == "", res.stderr[-4000:]
    assert res.stdout.strip(), "the demo printed nothing"
    out = tmp_path / "runs" / "demos" / name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cases", "runs"], "a demo writes only runs/demos/<name>/"
    assert [p.name for p in (tmp_path / "runs").rglob("*") if p.is_dir()] == ["demos", name]
    figures = sorted(out.glob("*.png"))
    for png in figures:
        assert png.read_bytes()[:8] == PNG and png.stat().st_size > 10_000, f"{png.name} is not a drawn figure"
    # the script saves every figure it shows: as many as the rendered page has
    assert len(figures) == len(page_figures(name)) > 0


@pytest.mark.parametrize("name", render.DEMOS)
def test_demo_uses_the_public_api_only(name):
    tree = ast.parse((DEMOS / f"{name}.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules = [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            modules = [(node.module, a.name) for a in node.names]
        else:
            continue
        for module, imported in modules:
            if module.split(".")[0] == "chutefem":
                assert module in PUBLIC_MODULES, f"{name}.py imports {module}, not part of the public API"
                assert not (imported or "").startswith("_"), f"{name}.py imports the private {module}.{imported}"
    assert not re.search(r"\._[a-z]", (DEMOS / f"{name}.py").read_text()), f"{name}.py uses a private attribute"


@pytest.mark.parametrize("name", render.DEMOS)
def test_rendered_page_is_current(name):
    page = render.PAGES / f"{name}.md"
    reasons = render.stale(DEMOS / f"{name}.py", page)
    assert not reasons, f"docs/demos/{name}.md is stale ({'; '.join(reasons)}): run `make demos` and commit the page"
    text = page.read_text()
    assert "A generated page" in text and "at full size" in text, "the page was not rendered at full size"
    for figure in page_figures(name):
        assert (page.parent / figure).read_bytes()[:8] == PNG, f"{figure} is missing from docs/demos/"


def test_a_stale_page_is_detected(tmp_path):
    """The check above can fail: a changed code line, a changed sentence, another script name."""
    name = render.DEMOS[0]
    source = (DEMOS / f"{name}.py").read_text()
    page = render.PAGES / f"{name}.md"
    changed_code = source.replace("sol = chutefem.solve(case)", "sol = chutefem.solve(case, method='fem')", 1)
    changed_prose = source.replace("# ## Load and solve", "# ## Load, then solve", 1)
    for i, text in enumerate((changed_code, changed_prose)):
        assert text != source
        script = tmp_path / str(i) / f"{name}.py"
        script.parent.mkdir()
        script.write_text(text)
        assert render.stale(script, page), f"variant {i} was not detected"
    renamed = tmp_path / "renamed.py"
    renamed.write_text(source)
    assert any("does not name its script" in r for r in render.stale(renamed, page))
