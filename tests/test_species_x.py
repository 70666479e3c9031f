"""The box scheme's species equation along x (fem/box.py, numerics.species_x): backward Euler is
causal, each node column's species equation sees only its own and the upstream column; the
Galerkin form (kept for comparison) couples each column to its downstream neighbour too."""

import dolfinx_solver  # noqa: F401  (before dolfinx)
import numpy as np
import ufl
from conftest import CASES
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI

from chutefem.fem.jit import compile_form
from chutefem.fem.problem import ChuteProblem
from chutefem.fem.states import naive_guess
from chutefem.loading import load_case


def species_coupling(species_x: str) -> np.ndarray:
    """Largest |dR_f(column i) / d f(column j)| for j - i = -1, 0, +1, +2 (coupled box scheme, f unknown),
    at the naive start of the default case on 6 x 4 cells (one rank: every dof is local)."""
    case = load_case(CASES / "default.yaml", ["numerics.nx=6", "numerics.nxi=4", f"numerics.species_x={species_x}",
                                              "numerics.species_unknown=fraction", "material.density_ratio=3"])
    pb = ChuteProblem.of_case(case, comm=MPI.COMM_SELF)
    pb.expand(naive_guess(pb))
    J = _dense(fpetsc.assemble_matrix(compile_form(ufl.derivative(pb.F_ufl, pb.w))))
    bs = pb.V.dofmap.index_map_bs
    c = pb.components.index("f")
    x = pb.V.tabulate_dof_coordinates()[:, 0]
    cols = np.unique(np.round(x, 9))
    col_of = np.searchsorted(cols, np.round(x, 9))
    f_dofs = np.arange(x.size) * bs + c
    out = np.zeros(4)
    for k, shift in enumerate((-1, 0, 1, 2)):
        for i in range(1, cols.size - 2):
            rows = f_dofs[col_of == i]
            nbr = f_dofs[col_of == i + shift]
            out[k] = max(out[k], np.abs(J[np.ix_(rows, nbr)]).max())
    pb.release()
    return out


def _dense(A):
    A.assemble()
    d = A.convert("dense").getDenseArray().copy()
    A.destroy()
    return d


def test_backward_euler_species_equation_is_causal_in_x():
    up, own, down, down2 = species_coupling("euler")
    assert up > 0.0 and own > 0.0
    assert down == 0.0 and down2 == 0.0  # no downstream column enters column i's equation


def test_galerkin_species_equation_couples_the_downstream_column():
    up, own, down, _ = species_coupling("galerkin")
    assert down > 1e-3 * own  # what the causal scheme removes
