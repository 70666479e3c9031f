"""numerics.petsc_options reach the solver, merged over newton.PETSC_OPTIONS, and the KSP
tolerances apply (with ksp_type preonly, KSPSetFromOptions never reads them: the lagged LU's
GMRES ran at PETSc's defaults rtol 1e-5, max_it 10000 until newton.py set them itself)."""

import numpy as np
import pytest
from conftest import TINY_FEM

from chutefem.loading import load_case

TINY_FLOW = ["scene=flow", *TINY_FEM]


def _problem(extra=()):
    """The Newton solver of a tiny flow case (its options under the prefix opts_test_)."""
    import dolfinx_solver  # noqa: F401
    from mpi4py import MPI

    from chutefem.fem.newton import NewtonSolver, newton_options
    from chutefem.fem.problem import ChuteProblem

    case = load_case(None, TINY_FLOW + list(extra))
    return NewtonSolver(ChuteProblem.of_case(case, comm=MPI.COMM_SELF), newton_options(case), prefix="opts_test_")


def _solve(nw):
    from chutefem.fem.states import naive_guess

    return nw.solve(naive_guess(nw.problem))


def test_ksp_tolerances_are_the_modules_not_petscs_defaults():
    from chutefem.fem import lagging, newton

    pb = _problem()
    rtol, atol, _, max_it = pb.snes.getKSP().getTolerances()
    assert (rtol, atol, max_it) == (newton.KSP_RTOL, 0.0, 2 * lagging.LAG_MAX_KSP_ITS)
    pb.release()


def test_case_options_override_the_defaults_and_reach_mumps():
    from petsc4py import PETSc

    pb = _problem(["numerics.petsc_options={ksp_rtol: 1.0e-7, ksp_max_it: 7, mat_mumps_icntl_14: 333}"])
    ksp = pb.snes.getKSP()
    rtol, _, _, max_it = ksp.getTolerances()
    assert (rtol, max_it) == (1e-7, 7)
    its, reason = _solve(pb)
    assert reason > 0
    assert ksp.getPC().getFactorMatrix().getMumpsIcntl(14) == 333
    assert ksp.getPC().getFactorMatrix().getMumpsIcntl(7) == 4  # the default ordering (PORD) stays
    pb.release()
    # removed from PETSc's global database after use: solvers never share options
    assert not any(k.startswith("opts_test_") for k in PETSc.Options().getAll())


def test_an_option_changes_the_solve_and_the_result_stays():
    """A user option that changes the linear algebra (METIS ordering instead of PORD) gives the
    same solution to Newton's tolerance."""
    a, b = _problem(), _problem(["numerics.petsc_options={mat_mumps_icntl_7: 5}"])
    for nw in (a, b):
        assert _solve(nw)[1] > 0
    assert b.snes.getKSP().getPC().getFactorMatrix().getMumpsIcntl(7) == 5
    ha, hb = (nw.problem.red.gather_columns(nw.x) for nw in (a, b))
    assert np.max(np.abs(ha - hb)) == pytest.approx(0.0, abs=1e-9)
    a.release()
    b.release()


def test_a_case_with_options_stays_hashable():
    a = load_case(None, ["numerics.petsc_options={ksp_rtol: 1.0e-8}"])
    assert hash(a) == hash(load_case(None, ["numerics.petsc_options={ksp_rtol: 1.0e-8}"])) != hash(load_case())
