"""A large system's solve on a small case (the thresholds lowered): the lean Newton (single-precision
LU, no full Jacobian beside its factors, every lagged step on differences of F), its fallback to a
double-precision LU, and the start from fewer columns (fem/strategy.py, Strategy.column_coarse) reach the
discrete solution of the default path, to its tolerance."""

import dolfinx_solver  # noqa: F401
import numpy as np
import pytest
from conftest import CASES, TWO_LEVELS, fem_problem, solve_fem

from chutefem.case_model import build_model
from chutefem.fem import newton, strategy
from chutefem.fem.diagnostics import heights
from chutefem.fem.discretisation import Discretisation
from chutefem.loading import load_case


@pytest.fixture(scope="module")
def reference(two_level_case):
    nw, report = solve_fem(two_level_case)
    assert not nw.lean and not nw.policy.single
    state, h = nw.x.getArray().copy(), heights(nw.problem, nw.x)
    nw.release()
    return state, h


def _agrees(nw, reference):
    state, h = reference
    assert np.max(np.abs(nw.x.getArray() - state)) < 1e-8
    assert np.max(np.abs(heights(nw.problem, nw.x) - h)) < 1e-9


def test_the_lean_newton_reaches_the_default_solution(two_level_case, reference, monkeypatch):
    monkeypatch.setattr(newton, "LEAN_MIN_UNKNOWNS", 1)
    nw, report = solve_fem(two_level_case)
    assert nw.lean and nw.policy.single and nw.jacobian is None  # the full J freed once reduced
    assert report.stages[-1]["converged"]
    F = nw.snes.getKSP().getPC().getFactorMatrix()
    assert F.getMumpsInfog(22) > 0  # a MUMPS factorisation ran
    assert F.getMumpsIcntl(7) == newton.LEAN_ORDERING
    _agrees(nw, reference)
    # a linear solve after Newton assembles J again and solves with the single factors (GMRES)
    b = nw.F.duplicate()
    b.set(1.0)
    x = nw.linear_solve(b)
    assert nw.stats.linear_solves == 1 and x.norm() > 0
    nw.release()


def test_a_single_lu_that_gmres_cannot_use_falls_back_to_double(two_level_case, reference, monkeypatch):
    """GMRES behind a fresh single-precision LU needs 2-3 iterations; allowing one (the refresh
    rule's limit at 1) makes every such solve a failure, which must switch the factorisation to
    double precision and still converge to the same solution."""
    monkeypatch.setattr(newton, "LEAN_MIN_UNKNOWNS", 1)
    monkeypatch.setattr(newton, "LAG_MAX_KSP_ITS", 1)
    nw, report = solve_fem(two_level_case)
    assert not nw.policy.single and "pc_precision" not in nw.options
    assert report.stages[-1]["converged"]
    _agrees(nw, reference)
    nw.release()


def test_a_user_precision_is_kept(two_level_case):
    c = load_case(CASES / "default.yaml", TWO_LEVELS + ["numerics.petsc_options={pc_precision: single}"])
    nw = fem_problem(c)
    assert nw.policy.single and not nw.lean
    nw.release()


def test_a_large_case_starts_from_fewer_columns(two_level_case, reference, monkeypatch):
    target = strategy.target_grid(two_level_case, build_model(two_level_case), Discretisation.of_case(two_level_case))
    assert strategy.column_coarse_grid(target) is None  # 9600 cells: below the threshold
    monkeypatch.setattr(strategy, "COLUMN_COARSE_MIN_CELLS", 1000)
    coarse = strategy.column_coarse_grid(target)
    assert np.array_equal(coarse.xi_nodes(), target.xi_nodes())
    x, xc = target.x_nodes(), coarse.x_nodes()
    assert np.isin(xc, x).all() and np.array_equal(xc[:17], x[:17]) and xc[-1] == x[-1]  # the inlet's all kept
    steps = np.diff(np.searchsorted(x, xc))
    assert steps.max() == strategy.COLUMN_COARSENING and (np.diff(steps) >= 0).all()  # strides 1, 2, 4, 8
    nw, report = solve_fem(two_level_case)
    assert [(s["kind"], s["mesh"], s["converged"]) for s in report.stages] == [
        ("marching", coarse.label, True), ("columns", "160x60", True)]
    _agrees(nw, reference)
    nw.release()


def test_a_column_coarse_start_that_fails_hands_over_to_the_marching_start(two_level_case, reference, monkeypatch):
    monkeypatch.setattr(strategy, "COLUMN_COARSE_MIN_CELLS", 1000)
    monkeypatch.setattr(strategy, "DIRECT_MAX_IT", 1)  # nothing converges in one step: all the way down
    nw, report = solve_fem(two_level_case)
    kinds = [(s["kind"], s["converged"]) for s in report.stages]
    assert kinds[:2] == [("marching", False), ("marching", False)]  # the coarse columns, then the fine
    assert report.stages[-1]["converged"]
    _agrees(nw, reference)
    nw.release()
