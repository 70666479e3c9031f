"""A Newton solver nobody references any more is freed, with its mesh, matrices and MPI communicators.

PETSc holds the callbacks a solver hands it in C, out of the garbage collector's sight; a bound
method there kept every abandoned solver alive (its mesh's duplicated communicators too), and a
process that built a few hundred of them ran out of MPI communicators and died. The solver hands
PETSc weak references only (fem/newton.py), so dropping it frees it, released or not.
"""

import gc
import weakref

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
from conftest import CASES, SMALL_FEM, fem_problem, solve_fem
from petsc4py import PETSc

from chutefem.loading import load_case


def _dropped(make):
    """Weak references to the solver ``make()`` returns, its mesh and its SNES, the solver's options
    prefix, after the only strong reference is dropped and the garbage collected."""
    nw = make()
    assert _options_with(nw.prefix)  # the late (MUMPS) options stay until a factorisation or release
    refs = weakref.ref(nw), weakref.ref(nw.problem.mesh), weakref.ref(nw.snes)
    prefix = nw.prefix
    del nw
    gc.collect()
    return refs, prefix


def _options_with(prefix):
    return [k for k in PETSc.Options().getAll() if k.startswith(prefix)]


def test_an_unsolved_solver_is_freed_with_its_mesh_and_options():
    refs, prefix = _dropped(lambda: fem_problem(load_case(CASES / "default.yaml", SMALL_FEM)))
    assert all(r() is None for r in refs)
    assert _options_with(prefix) == []


def test_a_solved_unreleased_solver_is_freed_too():
    def solved():
        nw, _ = solve_fem(load_case(CASES / "default.yaml", SMALL_FEM))
        assert nw.snes.getConvergedReason() > 0
        return nw

    refs, prefix = _dropped(solved)
    assert all(r() is None for r in refs)
    assert _options_with(prefix) == []
