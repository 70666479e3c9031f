"""Render the demos into the documentation: each script run as a notebook, written as a Markdown page.

    python demos/render.py [NAME ...] [--out docs/demos] [--check]

Each demo (``demos/<name>.py``, jupytext's percent format) is read by jupytext, executed cell by
cell in a fresh Python kernel by nbclient, in a temporary folder that holds a copy of ``cases/``
(so a demo writes nothing into the repository), and exported by nbconvert's MarkdownExporter:
``<out>/<name>.md`` with the prose, the code, the printed output and the figures
(``<out>/<name>_files/*.png``). The page opens with a note naming its script and the command,
date and commit that rendered it. A page is replaced only once its demo has run to the end; a
cell that fails, or writes to stderr, stops the render with the cell and the message.

Demos run at full size unless the environment says ``CHUTEFEM_DEMO_SIZE=small`` (the test suite's
switch), and the note says which. ``--check`` executes nothing: it lists the pages whose code or
prose differs from their script (as tests/test_demos.py does) and exits 1 if there are any.

Needs the ``dev`` extra (nbconvert, nbclient, ipykernel); ``--check`` needs only jupytext.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from chutefem.provenance import table_note

# in reading order (mkdocs.yml's nav and docs/index.md list them in this order)
DEMOS = ("default_case", "sweep", "sensitivities", "fem_vs_marching")
PAGES = ROOT / "docs" / "demos"
FENCED_PYTHON = re.compile(r"^```python\n(.*?)\n```$", re.S | re.M)


class RenderError(Exception):
    """A demo that did not run cleanly: its page is left as it was."""


def read_demo(script: Path):
    """The demo as a notebook (jupytext's percent format; no outputs)."""
    import jupytext

    return jupytext.read(script, fmt="py:percent")


def cells(script: Path, kind: str) -> list[str]:
    """The sources of the script's cells of ``kind`` (code | markdown), in order."""
    return [c.source for c in read_demo(script).cells if c.cell_type == kind]


def stale(script: Path, page: Path) -> list[str]:
    """Why ``page`` is not the rendering of ``script`` (empty: it is): the code cells must be the
    page's python blocks, in order, and every paragraph of prose must appear in it as written."""
    if not page.is_file():
        return [f"{page.name} does not exist"]
    text = page.read_text()
    reasons = []
    code, shown = cells(script, "code"), FENCED_PYTHON.findall(text)
    if code != shown:
        first = next((i for i, (a, b) in enumerate(zip(code, shown)) if a != b), min(len(code), len(shown)))
        reasons.append(f"code cell {first + 1} differs ({len(code)} code cells in the script, "
                       f"{len(shown)} on the page)")
    for i, prose in enumerate(cells(script, "markdown")):
        missing = [para for para in prose.split("\n\n") if para not in text]  # the note splits the first cell
        if missing:
            reasons.append(f"prose cell {i + 1} ({missing[0].splitlines()[0][:60]!r}) is not on the page")
    if f"`demos/{script.name}`" not in text:
        reasons.append(f"the page does not name its script demos/{script.name}")
    return reasons


def execute(nb, timeout: int):
    """Run every cell of ``nb`` in a fresh kernel, in a temporary folder holding a copy of cases/; the
    notebook with its outputs. A failing cell raises nbclient's CellExecutionError."""
    from nbclient import NotebookClient

    with tempfile.TemporaryDirectory(prefix="chutefem-demo-") as work:
        shutil.copytree(ROOT / "cases", Path(work) / "cases")
        # the kernel shows figures inline unless MPLBACKEND says otherwise: a caller's Agg would hide them
        os.environ.pop("MPLBACKEND", None)
        NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": work}}).execute()
    return nb


def check_clean(nb, name: str) -> None:
    """Refuse a notebook whose cells wrote to stderr (warnings have no place in a page, and carry paths)."""
    for i, cell in enumerate(c for c in nb.cells if c.cell_type == "code"):
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream" and out.get("name") == "stderr":
                raise RenderError(f"demos/{name}.py: code cell {i + 1} wrote to stderr:\n{out['text']}\n"
                                  "fix the demo (or the warning's cause) and render again")


def to_markdown(nb, name: str, note: str) -> tuple[str, dict[str, bytes]]:
    """The page's Markdown and its figures (file name -> PNG bytes), the note after the title."""
    from nbconvert import MarkdownExporter

    body, resources = MarkdownExporter().from_notebook_node(
        nb, resources={"unique_key": name, "output_files_dir": f"{name}_files"})
    title, rest = body.lstrip().split("\n", 1)
    body = f"{title}\n\n!!! note \"A generated page\"\n    {note}\n{rest}"
    body = body.replace("![png](", "![figure](")
    return body.rstrip() + "\n", resources.get("outputs", {})


def write_page(out: Path, name: str, body: str, figures: dict[str, bytes]) -> Path:
    """Write the page and its figures beside each other, replacing the old ones only when all is written."""
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=out))
    try:
        (staging / f"{name}_files").mkdir()
        for filename, data in figures.items():
            (staging / filename).write_bytes(data)
        (staging / f"{name}.md").write_text(body)
        shutil.rmtree(out / f"{name}_files", ignore_errors=True)
        (staging / f"{name}_files").replace(out / f"{name}_files")
        (staging / f"{name}.md").replace(out / f"{name}.md")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out / f"{name}.md"


def render(name: str, out: Path, timeout: int, note: str) -> Path:
    """Execute demos/<name>.py and write its page, opened by ``note`` and how long the demo took."""
    from nbclient.exceptions import CellExecutionError

    script = HERE / f"{name}.py"
    size = os.environ.get("CHUTEFEM_DEMO_SIZE", "full")
    start = time.perf_counter()
    try:
        nb = execute(read_demo(script), timeout)
    except CellExecutionError as err:
        raise RenderError(f"demos/{name}.py failed; its page is left as it was:\n{err}") from None
    check_clean(nb, name)
    note += (f" From `demos/{name}.py`, at {size} size, in {time.perf_counter() - start:.0f} s. Edit the "
             "script, not this page: `make demos` renders it again.")
    return write_page(out, name, *to_markdown(nb, name, note))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", metavar="NAME", help=f"demos to render (default: all of {', '.join(DEMOS)})")
    ap.add_argument("--out", type=Path, default=PAGES, help="folder of the pages (default docs/demos)")
    ap.add_argument("--timeout", type=int, default=1800, help="seconds allowed per cell")
    ap.add_argument("--check", action="store_true", help="only list the pages that differ from their scripts")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in DEMOS]
    if unknown:
        ap.error(f"no demo {', '.join(unknown)}; the demos are {', '.join(DEMOS)}")
    names = args.names or list(DEMOS)
    if args.check:
        problems = {n: stale(HERE / f"{n}.py", args.out / f"{n}.md") for n in names}
        for n, reasons in problems.items():
            print(f"{n}: " + ("; ".join(reasons) if reasons else "current"))
        return 1 if any(problems.values()) else 0
    # the code that renders, stated before any page is written (a written page is not a change to the code)
    note = table_note(["demos/render.py", *args.names], ROOT)
    for i, n in enumerate(names):
        print(f"{n}: rendering ...", flush=True)
        try:
            print(f"{n}: wrote {render(n, args.out, args.timeout, note)}")
        except RenderError as err:
            rest = f"\nnot rendered after it: {', '.join(names[i + 1:])}" if names[i + 1:] else ""
            print(f"{err}{rest}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
