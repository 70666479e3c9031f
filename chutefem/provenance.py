"""Where a run's numbers came from: the ``provenance`` block of ``summary.json``.

One function, :func:`provenance`, returns a JSON-ready dict: the chutefem
version and, when chutefem is imported from a git checkout, its commit and
whether the checkout had uncommitted changes (to anything but the tables and
figures the scripts regenerate); the versions of the libraries that decide
the numbers (dolfinx, PETSc, numpy, scipy) and of Python; the
number of MPI ranks; the command line; the UTC start time. With it a figure
in a paper can be traced to the code and the command that made it.

Versions are read without importing what a run did not import (a marching
run never loads dolfinx or PETSc): from the loaded module when there is one,
else from the installed distribution's metadata. Nothing here raises: a
version or a commit that cannot be found is ``None``.
"""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

from . import __version__

# the distributions that may provide each library, first match wins (pip wheels, then conda/source builds)
_DISTRIBUTIONS = {
    "dolfinx": ("dolfinx-solver-real", "fenics-dolfinx"),
    "petsc": ("petsc4py",),
    "numpy": ("numpy",),
    "scipy": ("scipy",),
}


def _distribution_version(names: tuple[str, ...]) -> str | None:
    for name in names:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def _loaded_version(library: str) -> str | None:
    """The version of a library this process has already imported, else None."""
    if library == "petsc":
        petsc = sys.modules.get("petsc4py.PETSc")
        return ".".join(map(str, petsc.Sys.getVersion())) if petsc is not None else None
    module = sys.modules.get(library)
    return getattr(module, "__version__", None) if module is not None else None


def _petsc4py_version() -> str | None:
    """petsc4py's own version (released in lockstep with PETSc, so PETSc's), read without initialising
    PETSc; the dolfinx wheel vendors petsc4py without its metadata, hence the import of the bare package."""
    try:
        try:
            import dolfinx_solver  # noqa: F401  (orders MPI ahead of the bindings; refuses a foreign petsc4py)
        except ImportError:  # a conda or source build of dolfinx has no such shim
            pass
        import petsc4py

        return petsc4py.__version__
    except Exception:
        return None


def library_versions() -> dict[str, str | None]:
    versions = {lib: _loaded_version(lib) or _distribution_version(d) for lib, d in _DISTRIBUTIONS.items()}
    versions["petsc"] = versions["petsc"] or _petsc4py_version()
    return versions


GENERATED = ("docs/results", "postprocess/figures")  # written by the benchmark and postprocess scripts


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        res = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):  # no git, or it hangs
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def git_state(package_dir: Path | None = None) -> dict[str, str | bool | None]:
    """Commit and dirty flag of the checkout chutefem is imported from (both None outside one).

    Only a checkout whose top level holds this package counts: an installed
    chutefem inside some other repository (a virtualenv in a project folder)
    reports no commit rather than that repository's.
    """
    package_dir = Path(package_dir or Path(__file__).resolve().parent)
    top = _git(["rev-parse", "--show-toplevel"], package_dir)
    if top is None or Path(top).resolve() != package_dir.parent.resolve():
        return {"git_commit": None, "git_dirty": None}
    commit = _git(["rev-parse", "HEAD"], package_dir)
    # the outputs that scripts regenerate are not the code that made them: a script that has
    # already written one of its tables must not call the next one "uncommitted"
    generated = [f":(exclude){g}" for g in GENERATED]
    status = _git(["status", "--porcelain", "--untracked-files=no", "--", ".", *generated], Path(top))
    return {"git_commit": commit, "git_dirty": None if status is None else bool(status)}


def provenance(ranks: int, argv: list[str] | None = None, started: datetime | None = None) -> dict:
    """The provenance block of one run.

    ``ranks``: MPI ranks of the run (``comm.size``); ``argv``: the command line
    (default ``sys.argv``); ``started``: the run's start (default now), stored
    in UTC as ISO 8601.
    """
    started = started or datetime.now(UTC)
    return {
        "chutefem": __version__,
        **git_state(),
        **library_versions(),
        "python": sys.version.split()[0],
        "mpi_ranks": int(ranks),
        "command": list(sys.argv if argv is None else argv),
        "started_utc": started.astimezone(UTC).isoformat(timespec="seconds"),
    }


def _shown_arg(arg: str, root: Path) -> str:
    """A command-line argument as a results table may show it: paths inside the repository relative to it,
    absolute paths outside it by their name only (a committed table never carries a machine's path);
    a comma-separated list (``--src A,B``) item by item."""
    if "," in arg:
        return ",".join(_shown_arg(part, root) for part in arg.split(","))
    p = Path(arg)
    if not p.is_absolute():
        return arg
    try:
        return str(p.resolve().relative_to(root.resolve()))
    except ValueError:
        return f".../{p.name}"


def table_note(argv: list[str], root: Path, when: datetime | None = None) -> str:
    """The sentence a script-written results table (docs/results/*.md) opens with: the command that wrote
    it (``argv`` = [script, *args]), when (UTC date) and from which code (version, commit, dirty flag)."""
    when = (when or datetime.now(UTC)).astimezone(UTC)
    command = " ".join(["python", *(_shown_arg(a, root) for a in argv)])
    git = git_state()
    code = f"chutefem {__version__}"
    if git["git_commit"]:
        code += f" at commit {git['git_commit'][:10]}" + (" with uncommitted changes" if git["git_dirty"] else "")
    return f"Written by `{command}` on {when:%Y-%m-%d} (UTC), {code}."


# table_note's sentence read back: the script, its arguments, the date, the commit and the dirty flag
_TABLE_NOTE = re.compile(r"^Written by `python (?P<script>\S+)(?P<args>[^`]*)` on (?P<date>\d{4}-\d\d-\d\d) \(UTC\), "
                         r"chutefem \S+(?: at commit (?P<commit>[0-9a-f]{7,40})"
                         r"(?P<dirty> with uncommitted changes)?)?\.")


def read_table_note(text: str) -> re.Match | None:
    """The provenance of a results table from its text (the sentence :func:`table_note` wrote, at its
    start): groups ``script``, ``args``, ``date``, ``commit`` and ``dirty``; None without one."""
    return _TABLE_NOTE.match(text)


def write_table(path: Path, rows: list[str], argv: list[str], root: Path, remark: str = "") -> None:
    """Write a results table: :func:`table_note`'s sentence and ``remark`` (what the figures are, how
    measured) as one paragraph, a blank line, then the Markdown ``rows``; creates the folder."""
    note = table_note(argv, root) + (f" {remark}" if remark else "")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(note + "\n\n" + "\n".join(rows) + "\n")
