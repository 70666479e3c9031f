import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from figures import Figures, check_text, documented

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"
RECORDS = pytest.StashKey[list]()


def pytest_addoption(parser):
    parser.addoption("--record-figures", metavar="FILE", default=None,
                     help="write every figure the tests measure to FILE (JSON) and hold no pin against its table: "
                          "what benchmarks/verification.py runs to rewrite docs/results/verification_*.md")


def pytest_configure(config):
    config.stash[RECORDS] = []


def pytest_sessionfinish(session):
    target = session.config.getoption("record_figures")
    if target:
        Path(target).write_text(json.dumps([r.as_json() for r in session.config.stash[RECORDS]], indent=1))


@pytest.fixture
def figures(request, record_property):
    """The test's figures (tests/figures.py): asserted as the pages state them and recorded."""
    recording = request.config.getoption("record_figures") is not None
    test = request.node.nodeid.split("/", 1)[-1]
    fig = Figures(test, check_text(request.function.__doc__), recording, {} if recording else documented())
    yield fig
    request.config.stash[RECORDS].extend(fig.records)
    record_property("figures", {r.figure: r.values for r in fig.records})


def in_ci() -> bool:
    """CI=true (GitHub Actions, GitLab, .ci/run): a test that cannot run there is a failure, not a skip."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def require(found, what: str, hint: str):
    """``found`` if it is not None; else skip the test locally, and fail it under CI=true, where a
    skip would leave a whole verification row unexercised behind a green run."""
    if found is not None:
        return found
    message = f"{what} not found ({hint})"
    if in_ci():
        pytest.fail(f"{message}; CI=true: a missing tool is a failure here, not a skip", pytrace=False)
    pytest.skip(message)


def mpiexec() -> str:
    """The mpiexec of the Python environment (the mpich wheel puts it next to the interpreter), else
    the one on PATH; skips the test (fails it under CI=true) when there is none."""
    here = Path(sys.executable).parent / "mpiexec"
    found = str(here) if here.exists() else shutil.which("mpiexec")
    return require(found, "mpiexec", "next to the Python executable or on PATH")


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


def cli_sets(overrides) -> list[str]:
    """``overrides`` as the CLI takes them: ``--set`` before each, in the same order."""
    return [a for o in overrides for a in ("--set", o)]


# -- the repeated tiny cases (overrides of a case file, in the order the tests have always used) -----

# 12 x 4 cells on a 100 d chute: the smallest FEM problem, for tests of the solver's plumbing (its
# PETSc options, its parameter Constants) that need a problem, not an accurate one
TINY_FEM = ["numerics.nx=12", "numerics.nxi=4", "chute.length=100.0"]
# 30 x 6 cells on a 200 d chute: a FEM solve small enough to repeat many times, for the tests that do
# (central differences in sensitivity, least-squares fits in calibration)
SMALL_FEM = ["numerics.nx=30", "numerics.nxi=6", "chute.length=200"]
# 125 x 13 cells on the case's own chute: the coarse FEM mesh on which the flux constraints are
# checked column by column
COARSE_FEM = ["numerics.nx=125", "numerics.nxi=13"]
# 50 x 10 cells on the case's own chute: a coarse CLI-sized FEM run (compare, the stiff matrix)
FEM_50x10 = ["numerics.nx=50", "numerics.nxi=10"]
# a 100 d chute on 20 x 8 cells: a small run whose output files the tests read (cli_sets(SMALL_RUN))
SMALL_RUN = ["chute.length=100", "numerics.nx=20", "numerics.nxi=8"]


# 160 x 60 = 9600 cells: two sequencing levels (strategy.MAX_COARSE_CELLS = 8000), so that the
# finest mesh is tried first (Strategy.direct); below the columns start's and the lean thresholds
TWO_LEVELS = ["numerics.nx=160", "numerics.nxi=60"]


@pytest.fixture(scope="session")
def two_level_case():
    """The default case on TWO_LEVELS cells."""
    from chutefem.loading import load_case

    return load_case(CASES / "default.yaml", TWO_LEVELS)


def solve_fem(case, comm=None, parameters=()):
    """The FEM strategy on ``case`` with the marching start, quietly: (the converged solver, its report);
    the solver's ``problem`` holds the mesh and forms (``parameters`` as fields)."""
    from mpi4py import MPI

    from chutefem.case_model import build_model
    from chutefem.fem.strategy import Strategy
    from chutefem.runs.dispatch import marching_start, quiet

    model = build_model(case)
    strategy = Strategy(case, model, comm or MPI.COMM_SELF, log=quiet, start=marching_start(case, model, quiet),
                        parameters=parameters)
    return strategy.run(), strategy.report


def fem_problem(case, grid=None, comm=None, parameters=()):
    """The FEM problem of ``case`` on ``grid`` (default: the case's) and its Newton solver, unsolved."""
    from mpi4py import MPI

    from chutefem.fem.newton import NewtonSolver, newton_options
    from chutefem.fem.problem import ChuteProblem

    pb = ChuteProblem.of_case(case, grid, comm or MPI.COMM_SELF, parameters)
    return NewtonSolver(pb, newton_options(case))


def march_profiles(case, **kw):
    """The marching solver on ``case``, quietly (``kw``: march's model, n, grading, dx, rtol): (its
    problem, its MarchResult, the column profiles at every station, in the solver's quadrature)."""
    from chutefem.marching.solve import column_profiles, march
    from chutefem.runs.dispatch import quiet

    pb, res = march(case, log=quiet, **kw)
    return pb, res, column_profiles(pb.column, res.x, res.z)


# the converged model on the default case: marching at nxi 400 graded 10 to the surface, rtol 1e-8
# (an independent discretisation; its own h error ~1e-5, its flux drift converges at order ~1.9)
FINE_MARCHING = ["numerics.nxi=400", "numerics.surface_grading=10", "numerics.rtol=1e-8"]


@pytest.fixture(scope="session")
def fine_marching_reference():
    """march_profiles of the default case on FINE_MARCHING, once per session: the reference the FEM's
    surface convergence and flux drift are measured against."""
    from chutefem.loading import load_case

    return march_profiles(load_case(None, FINE_MARCHING))


def central_difference_jacobian(column, z, a0, hist, rel_step=1e-7):
    """The marching column's residual Jacobian at ``z`` by central differences, one column per
    unknown (step ``rel_step * max(1, |z_k|)``): the reference the coloured complex-step Jacobian
    is checked against."""
    jac = np.empty((z.size, z.size))
    for k in range(z.size):
        e = np.zeros(z.size)
        e[k] = rel_step * max(1.0, abs(z[k]))
        jac[:, k] = (column.residual(z + e, a0, hist) - column.residual(z - e, a0, hist)) / (2 * e[k])
    return jac
