"""Stage decisions of the FEM Newton (fem/stopping.py): PETSc's default test kept, stagnation and
the residual floor added."""

import warnings

import dolfinx_solver  # noqa: F401
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from chutefem.fem import stopping

R = PETSc.SNES.ConvergedReason


def snes(rtol=1e-10, atol=1e-9):
    s = PETSc.SNES().create(MPI.COMM_SELF)
    s.setTolerances(rtol=rtol, atol=atol, stol=0.0)
    return s


def run(history, steps=None, stall=None, **tol):
    """Feed a residual history through a StageTest; the reason at each iteration."""
    s, seen = snes(**tol), []
    test = stopping.StageTest(lambda: seen, {}, MPI.COMM_SELF)
    test.stall = stall
    out = []
    for it, f in enumerate(history):
        seen.append(f)
        test.step = None if steps is None or it == 0 else steps[it]
        out.append(test(s, it, (1.0, 1.0, f)))
    return out


def test_default_decisions_are_petscs():
    """rtol relative to the stage's first residual, atol absolute, NaN a failure."""
    assert run([1e2, 1e-3, 1e-9])[-1] == R.CONVERGED_FNORM_RELATIVE    # 1e-9 <= 1e-10 * 1e2
    assert run([1e2, 1e-3, 1e-7])[-1] == R.ITERATING
    assert run([1e-10])[0] == R.CONVERGED_FNORM_ABS
    assert run([1e2, float("nan")])[-1] == R.DIVERGED_FUNCTION_NANORINF


def test_a_flat_residual_is_a_stagnated_stage():
    """The r = 5 marching start on 125 x 25 (316 -> 10.3 -> 9.9 .. 8.6 over 40 iterations):
    stopped once 8 iterations have cut it by less than 5 %."""
    hist = [315.8, 10.28, 9.885, 9.592, 9.426, 9.319, 9.300, 9.168, 9.069, 9.048, 9.032, 8.917, 8.908,
            8.737, 8.730, 8.729, 8.720, 8.690, 8.654, 8.654, 8.651, 8.644]
    reasons = run(hist)
    first = reasons.index(R.DIVERGED_LOCAL_MIN)
    assert first == 15 and set(reasons[:first]) == {R.ITERATING}  # 8.729 > 0.95 * 9.168


def test_slow_but_steady_convergence_is_not_stagnation():
    """The r = 4 sequencing stage on 250 x 50: a crawl of 6 iterations, then quadratic convergence."""
    hist = [40.05, 9.034, 1.218, 1.218, 1.218, 1.217, 1.214, 1.207, 1.192, 1.166, 1.100, 1.030, 0.9422,
            0.8684, 0.7666, 0.7009, 0.5655, 0.5132, 0.4712, 0.4240, 9.989e-3, 1.784e-3, 1.297e-4, 1.024e-5,
            5.136e-7, 1.146e-7, 6.213e-8, 3.265e-8, 1.649e-8, 7.328e-9, 2.198e-9]
    reasons = run(hist)
    assert R.DIVERGED_LOCAL_MIN not in reasons and reasons[-1] == R.CONVERGED_FNORM_RELATIVE


def test_floor_next_to_the_solution_converges_only_when_the_state_stopped_changing():
    """A residual sitting at 1.6e-6 (a saturated logit at the free surface): converged once the full
    Newton step is below STEP_TOL in the physical fields, not while the state still moves."""
    hist = [3.5e-2, 2.0e-4, 1.6e-6, 1.59e-6]
    assert run(hist, steps=[None, 1e-3, 1e-5, 1e-9])[-1] == R.CONVERGED_SNORM_RELATIVE
    assert run(hist, steps=[None, 1e-3, 1e-5, 1e-6])[-1] == R.ITERATING
    # quadratic phase: the default test decides, however small the step
    assert run([3.5e-2, 2.0e-4, 1.0e-8], steps=[None, 1e-3, 1e-9])[-1] == R.ITERATING


def test_physical_step_of_a_saturated_logit_is_its_change_in_f():
    x = np.array([-40.0, 0.0, 2.0, 25.0])   # g, g, u, h
    y = np.array([1.0, 1e-9, 1e-6, 25e-9])   # x -> x - y
    fields = {"g": np.array([0, 1]), "u": np.array([2]), "h": np.array([3])}
    step = stopping.physical_step(x, y, fields, {"u": 4.0, "h": 25.0})
    # g: -40 -> -41 moves f by 4e-18 (to first order), g at 0 by 2.5e-10; u by 1e-6 / 4; h by 1e-9
    assert np.isclose(step, 2.5e-7)
    assert stopping.physical_step(x[:2], y[:2], {"g": np.array([0])}, {}) < 1e-17
    # a round-off step of 1e3 in a saturated logit (f = 1e-34) is no step in f
    assert stopping.physical_step(np.array([-78.0]), np.array([-1e3]), {"g": np.array([0])}, {}) < 1e-30


def test_a_step_with_inf_or_nan_is_infinite_not_a_warning():
    """A singular factorisation's step (inf / NaN entries) must never pass the converged-floor test,
    and must not print numpy's 'invalid value' warning into a solver failure's message."""
    x = np.array([-800.0, 1.0])  # a saturated logit: f = 0
    fields = {"g": np.array([0]), "u": np.array([1])}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for bad in (np.inf, np.nan):
            assert stopping.physical_step(x, np.array([bad, 0.0]), fields, {"u": 1.0}) == np.inf


def test_a_warm_start_that_has_not_halved_its_residual_in_six_iterations_is_given_up():
    """The flow scene's neighbour at 1 deg (24 -> 15.7 in 6): diverged at the sixth iteration with
    the warm start's rule, iterating without it; the slowest working neighbour start of the
    29 deg grid (3.6 -> 1.4 in 6, then quadratic) passes."""
    from chutefem.fem.strategy import NEIGHBOUR_STALL

    crawl = [24.0, 21.8, 20.2, 18.9, 17.7, 16.7, 15.7, 14.7]
    works = [3.6, 3.3, 2.9, 2.6, 2.4, 1.9, 1.4, 3.9e-1, 6.7e-2, 5.3e-3, 3.5e-5, 4.2e-10]
    assert run(crawl, stall=NEIGHBOUR_STALL).index(R.DIVERGED_DTOL) == 6
    assert R.DIVERGED_DTOL not in run(crawl)
    reasons = run(works, stall=NEIGHBOUR_STALL)
    assert R.DIVERGED_DTOL not in reasons and reasons[-1] > 0  # converged
