"""The benchmark scripts' shared harness: run chutefem's command line from a source tree, time it
from outside, interleave source trees run by run, take medians and write the table.

A benchmark compares figures measured in one session on a shared machine, where the load
changes by a factor of several within minutes: so every timing is a cold start of the command
line timed from outside, the trees (this one and any ``--src`` tree, e.g. an older commit
exported with ``git archive <commit> | tar -x -C DIR``) take turns run by run, and tables quote
medians of repeats and ratios from the same session.

    from harness import Source, add_arguments, chutefem, interleaved, median, sources, summary, write_table
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from chutefem.provenance import write_table  # re-exported: the scripts' one table writer

__all__ = ["ROOT", "Run", "Source", "add_arguments", "chutefem", "interleaved", "median", "sources",
           "summary", "write_table"]

@dataclass(frozen=True)
class Source:
    """A source tree to run chutefem from, and its name in tables ("this tree" for ROOT)."""

    name: str
    path: Path


@dataclass(frozen=True)
class Run:
    """One timed command: wall-clock seconds measured from outside, its output and exit code
    (None: stopped at its timeout)."""

    wall: float
    stdout: str
    stderr: str
    returncode: int | None = 0


def sources(spec: str = "") -> list[Source]:
    """This tree followed by the comma-separated trees of ``spec`` (a script's ``--src``)."""
    others = [Path(p).resolve() for p in spec.split(",") if p.strip()]
    return [Source("this tree", ROOT)] + [Source(p.name, p) for p in others]


def add_arguments(parser: argparse.ArgumentParser, *, repeat: int, table: Path | None, src: bool = True) -> None:
    """The options the benchmarks share: --repeat, --table and (``src``: a script that times other
    trees too) --src. ``table`` None: the script derives its default (its docstring says how)."""
    parser.add_argument("--repeat", type=int, default=repeat, help=f"runs per configuration (default {repeat})")
    if src:
        parser.add_argument("--src", default="", help="other source trees to time alongside this one (comma-separated)")
    parser.add_argument("--table", type=Path, default=table,
                        help=f"where the table goes (default {table or 'named in the description'})")


def chutefem(args: Sequence[str], src: Source | Path = ROOT, *, ranks: int = 1, env: dict | None = None,
             cwd: Path | None = None, check: bool = True, wrapper: Sequence[str] = (),
             timeout: float | None = None, python: str = sys.executable) -> Run:
    """``python -m chutefem.cli ARGS`` from the tree ``src`` (its package first on PYTHONPATH), on
    ``ranks`` MPI ranks (the mpiexec beside this Python), behind ``wrapper`` (e.g. /usr/bin/time),
    timed from outside. A failed command stops the benchmark with the command and the end of its
    error output (``check``), since a table with a missing or failed run in it would be wrong;
    ``check=False`` returns it (a benchmark of failures records them). ``python``: the interpreter
    (another environment's); ``timeout``: seconds, after which the command is stopped."""
    path = src.path if isinstance(src, Source) else Path(src)
    cmd = [python, "-m", "chutefem.cli", *map(str, args)]
    if ranks > 1:
        mpiexec = shutil.which("mpiexec", path=str(Path(sys.executable).parent)) or "mpiexec"
        cmd = [mpiexec, "-n", str(ranks), *cmd]
    cmd = [*wrapper, *cmd]
    others = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and Path(p).resolve() != ROOT]
    run_env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(path), *others]), **(env or {}))
    t0 = time.perf_counter()
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd or path, env=run_env, timeout=timeout)
    except subprocess.TimeoutExpired:
        if check:
            raise SystemExit(f"benchmark run stopped after its timeout ({timeout:g} s): {' '.join(cmd)}") from None
        return Run(time.perf_counter() - t0, "", "", None)
    wall = time.perf_counter() - t0
    if check and res.returncode != 0:
        raise SystemExit(f"benchmark run failed (exit {res.returncode}): {' '.join(cmd)}\n{res.stderr[-2000:]}")
    return Run(wall, res.stdout, res.stderr, res.returncode)


def summary(folder: Path) -> dict:
    """The summary.json of a run folder."""
    return json.loads((Path(folder) / "summary.json").read_text())


def interleaved[T](variants: Iterable[T], repeat: int, measure: Callable[[T, int], object]) -> dict[T, list]:
    """``measure(variant, i)`` for i in range(repeat), the variants taking turns run by run (so that a
    change of the machine's load hits every variant alike): {variant: [result of each repeat]}."""
    variants = list(variants)
    results: dict[T, list] = {v: [] for v in variants}
    for i in range(repeat):
        for v in variants:
            results[v].append(measure(v, i))
    return results


def median(values: Iterable[float]) -> float:
    """The median (of repeated timings: robust to the one run another session's load slowed)."""
    return statistics.median(values)
