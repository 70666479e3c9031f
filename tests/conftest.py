import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


def run_cli(*args, cwd=None, timeout=600):
    """Run the chutefem CLI in a subprocess, as a user would."""
    env = dict(os.environ)
    env.pop("CHUTEFEM_DEBUG", None)
    return subprocess.run(
        [sys.executable, "-m", "chutefem.cli", *map(str, args)],
        capture_output=True, text=True, cwd=cwd or ROOT, env=env, timeout=timeout,
    )


@pytest.fixture
def cli():
    return run_cli


def solve_fem(case, comm=None):
    """The FEM strategy on ``case`` with the marching start, quietly: (problem, report)."""
    from mpi4py import MPI

    from chutefem.fem import strategy
    from chutefem.runs.dispatch import marching_start

    def quiet(*a, **k):
        return None

    return strategy.solve(case, comm or MPI.COMM_SELF, log=quiet, start=marching_start(case, quiet))
