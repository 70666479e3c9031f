"""How the FEM's mesh of a case is partitioned over the MPI ranks: run under mpiexec, prints JSON.

    mpiexec -n N python tests/mpi_partition.py [CASE] [--set KEY=VALUE ...]

For every column of nodes (one x) the ranks that own nodes in it: tests/test_fem_mpi.py
checks that a run meant to split columns across the ranks does split them. The mesh is the
one the solver builds for the case (strategy.target_grid, mesh.create_mesh), so its
partition is the solver's.
"""

import json
import sys

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
from dolfinx import fem
from mpi4py import MPI

from chutefem.case_model import build_model
from chutefem.fem import strategy
from chutefem.fem.discretisation import Discretisation
from chutefem.fem.mesh import create_mesh
from chutefem.loading import load_case


def main(argv: list[str]) -> None:
    case_path = argv[0] if argv and not argv[0].startswith("--") else None
    overrides = [argv[i + 1] for i, a in enumerate(argv) if a == "--set"]
    case = load_case(case_path, overrides)
    comm = MPI.COMM_WORLD
    mesh, _ = create_mesh(strategy.target_grid(case, build_model(case), Discretisation.of_case(case)), comm)
    V = fem.functionspace(mesh, ("Lagrange", 1))
    x = V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local, 0]
    owned = np.unique(np.round(x, 9))
    columns = comm.gather(owned.tolist(), root=0)
    if comm.rank == 0:
        allx = sorted(set().union(*columns))
        ranks = {x_: [r for r, cols in enumerate(columns) if x_ in set(cols)] for x_ in allx}
        print(json.dumps({"columns": len(allx), "split": sum(len(r) > 1 for r in ranks.values())}))


if __name__ == "__main__":
    main(sys.argv[1:])
