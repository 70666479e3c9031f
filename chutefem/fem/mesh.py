"""The fixed mapped domain [0, L] x [0, 1] in (x, xi = y/h(x)) as a dolfinx mesh.

A grid (chutefem/grids.py: the built-in MeshSpec of a case, or a NodeGrid read from a
gmsh file) is a tensor product of node vectors in x and xi; its cells are aligned in
columns, so that a function of x alone is exact on the mesh (h(x) lives on the columns).
The mesh is built from those node vectors directly, every node exactly on its column and
row, and every cell's vertices given in the tensor order (x first), which dolfinx keeps:
the reference axes of every cell are (x, xi), as the custom quadrature rules and the
box scheme's cell height (fem/quadrature.py, fem/box.py) assume (checked by
tests/test_fem_mms.py::test_mesh_reference_axes_align_with_x_and_xi;
dolfinx.mesh.create_rectangle does not have that property). Boundaries carry the tags
TAGS (the physical groups of the gmsh files that grids.write_msh writes).
"""

from __future__ import annotations

import basix.ufl
import dolfinx_solver  # noqa: F401  (before dolfinx)
import numpy as np
from dolfinx import mesh as dmesh
from mpi4py import MPI

from ..grids import TAGS, MeshSpec, NodeGrid, case_grid, tensor_cells

Grid = MeshSpec | NodeGrid

__all__ = ["TAGS", "Grid", "MeshSpec", "NodeGrid", "case_grid", "create_mesh"]


def _tag_boundaries(msh, length: float):
    fdim = msh.topology.dim - 1
    tx, txi = 1e-9 * length, 1e-9  # the nodes are exactly on their columns and rows
    sides = {"inlet": lambda p: np.abs(p[0]) < tx, "outlet": lambda p: np.abs(p[0] - length) < tx,
             "base": lambda p: np.abs(p[1]) < txi, "surface": lambda p: np.abs(p[1] - 1.0) < txi}
    facets, values = [], []
    for name, where in sides.items():
        f = dmesh.locate_entities_boundary(msh, fdim, where)
        facets.append(f)
        values.append(np.full(f.size, TAGS[name], dtype=np.int32))
    facets, values = np.concatenate(facets), np.concatenate(values)
    order = np.argsort(facets, kind="stable")  # a corner facet belongs to one side only: none here
    return dmesh.meshtags(msh, fdim, facets[order], values[order])


def create_mesh(grid: Grid, comm=MPI.COMM_WORLD):
    """(mesh, facet_tags) of ``grid`` on ``comm``; coordinates are (x, xi)."""
    x, xi = grid.x_nodes(), grid.xi_nodes()
    if comm.rank == 0:
        X, XI = np.meshgrid(x, xi, indexing="ij")
        points, cells = np.column_stack([X.ravel(), XI.ravel()]), tensor_cells(x.size - 1, xi.size - 1)
    else:  # rank 0 hands the whole grid to dolfinx, which partitions it
        points, cells = np.zeros((0, 2)), np.zeros((0, 4), dtype=np.int64)
    element = basix.ufl.element("Lagrange", "quadrilateral", 1, shape=(2,))
    msh = dmesh.create_mesh(comm, cells, element, points)
    msh.topology.create_connectivity(1, 2)
    return msh, _tag_boundaries(msh, float(x[-1]))
