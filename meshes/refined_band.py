"""A chute mesh with any node distribution, written from Python: cells refined in a band of x.

    python meshes/refined_band.py meshes/refined_band.msh

Every column-structured grid is a pair of node vectors (x along the chute, xi = y/h across the
layer); chutefem.grids.write_msh stores one as a gmsh file. Here: 250 columns, 4x denser between
x = 100 and 300 d (where the default case's layer is thinnest and its surface layer packs), and
rows graded 10 towards the free surface.
"""

import sys

import numpy as np

from chutefem.grids import NodeGrid, graded_nodes, write_msh

L = 1000.0
density = lambda x: 1.0 + 3.0 * ((x > 100.0) & (x < 300.0))  # relative node density
s = np.linspace(0.0, L, 20001)
cum = np.concatenate([[0.0], np.cumsum(density(0.5 * (s[1:] + s[:-1])) * np.diff(s))])
x = np.interp(np.linspace(0.0, cum[-1], 251), cum, s)  # equal shares of the density per cell
x[0], x[-1] = 0.0, L
grid = NodeGrid(tuple(x), tuple(graded_nodes(50, 10.0)))
print(f"wrote {write_msh(grid, sys.argv[1] if len(sys.argv) > 1 else 'refined_band.msh')} ({grid.label})")
