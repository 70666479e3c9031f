"""h(x) as an unknown of x alone: the column extension T = blockdiag(I, E).

All fields live in one blocked Lagrange space V; when the scene has a layer
height, its LAST component H is the 2D stand-in for h(x). E maps the 1D column
dofs h_j onto every 2D H-node of column j, so the reduced unknowns are
(all other dofs, h_j). Residual T^T R and Jacobian T^T (J T) (two PETSc products) are
exact: T^T sums each column's H-rows, i.e. tests the constraint rows with
column-constant functions, and no dense column coupling is ever formed.
This is the smallest exact system (a Lagrange-multiplier formulation in pure
UFL costs 2-3x time and memory).

T is a distributed PETSc AIJ matrix with *global* reduced column indices, so
it works for any dolfinx partition, columns split across ranks included:
no column-aligned partitioner is needed. With ``has_h=False`` (segregation
scene) T is the identity and the same Newton code runs unchanged. A scalar
space with ``has_h=True`` makes T^T the column-sum operator used for the
column diagnostics.

Reduced global layout (contiguous per rank, as PETSc requires):
    rank p owns [rstart_p, rstart_p + nnon_p + ncol_p)
      first nnon_p = (bs-1)*n_owned_nodes non-H dofs, node-major (node i, comp c)
      -> rstart_p + (bs-1)*i + c,
      then its share [cstart_p, cend_p) of the 1D columns (even split).
"""
from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before petsc4py)
import numpy as np
from petsc4py import PETSc


def cluster_centres(values, rtol: float = 1e-8):
    """Distinct coordinates up to rtol * max(span, 1), each the mean of its cluster, and the
    cluster's smallest value and the tolerance. gmsh transfinite nodes of one column (or row)
    differ by ~1e-12 relative: plain rounding could split one in two, so they are clustered."""
    v = np.sort(values)
    thr = rtol * max(v[-1] - v[0], 1.0)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(v) > thr) + 1])
    centres = np.array([v[a:b].mean() for a, b in zip(starts, np.append(starts[1:], v.size))])
    return centres, v[starts], thr


def nearest(values, centres) -> np.ndarray:
    """Index of the nearest of the sorted ``centres`` for each value."""
    i = np.clip(np.searchsorted(centres, values), 1, len(centres) - 1)
    return np.where(np.abs(values - centres[i - 1]) <= np.abs(values - centres[i]), i - 1, i)


class Reduction:
    def __init__(self, V, has_h: bool = True, rtol: float = 1e-8):
        comm = V.mesh.comm
        self.comm = comm
        im = V.dofmap.index_map
        bs = V.dofmap.index_map_bs
        self.bs = bs
        self.has_h = has_h
        nh = 1 if has_h else 0  # column-constant components (the last one, if any)
        self.nh = nh
        n_own = im.size_local
        self.n_own = n_own
        coords = V.tabulate_dof_coordinates()            # (n_local_nodes, 3)
        self.coords_own = coords[:n_own, :2].copy()
        # --- global column coordinates: all node x, clustered with a tolerance ---
        xs = np.unique(self.coords_own[:, 0])
        self.xcol, lows, thr = cluster_centres(np.concatenate(comm.allgather(xs)), rtol)
        bounds = np.append(lows, np.inf)
        ncol = self.xcol.size
        self.ncol = ncol
        col_of_node = np.searchsorted(bounds, self.coords_own[:, 0] + 0.5 * thr, side="right") - 1
        assert np.all(np.abs(self.xcol[col_of_node] - self.coords_own[:, 0]) < thr)
        self.col_of_node = col_of_node
        # --- reduced layout ---
        size, rank = comm.size, comm.rank
        cstarts = np.array([p * ncol // size for p in range(size + 1)]) if has_h else np.zeros(size + 1, int)
        self.cstart, self.cend = cstarts[rank], cstarts[rank + 1]
        nnon = (bs - nh) * n_own
        nnon_all = np.array(comm.allgather(nnon))
        ncol_all = np.diff(cstarts)
        nred_all = nnon_all + ncol_all
        rstarts = np.concatenate([[0], np.cumsum(nred_all)])
        self.rstart = rstarts[rank]
        self.nnon = nnon
        self.nred_local = nred_all[rank]
        self.nred_global = rstarts[-1]
        if has_h:
            owner = np.searchsorted(cstarts, np.arange(ncol), side="right") - 1
            self.col_gidx = rstarts[owner] + nnon_all[owner] + (np.arange(ncol) - cstarts[owner])
        else:
            self.col_gidx = np.zeros(0, dtype=np.int64)
        # --- T as local CSR (one entry per row) ---
        nrow = bs * n_own
        ja = np.empty(nrow, dtype=PETSc.IntType)
        node = np.repeat(np.arange(n_own), bs)
        comp = np.tile(np.arange(bs), n_own)
        non = comp < bs - nh
        ja[non] = self.rstart + (bs - nh) * node[non] + comp[non]
        if has_h:
            ja[~non] = self.col_gidx[col_of_node]
        ia = np.arange(nrow + 1, dtype=PETSc.IntType)
        a = np.ones(nrow, dtype=PETSc.ScalarType)
        self.T = PETSc.Mat().createAIJ(((nrow, PETSc.DETERMINE), (self.nred_local, PETSc.DETERMINE)),
                                       csr=(ia, ja, a), comm=comm)
        self.T.assemble()
        self.Jr = None
        self._JT = None  # J T, the first product of the reduction (ptap), kept for its reuse

    # ---- index helpers (local indices into the reduced vector's owned array) ----
    def red_local(self, nodes, comp):
        """local reduced indices of non-H components of owned nodes"""
        return (self.bs - self.nh) * np.asarray(nodes) + comp

    def h_local(self, cols):
        cols = np.asarray(cols)
        cols = cols[(cols >= self.cstart) & (cols < self.cend)]
        return self.nnon + cols - self.cstart

    def create_reduced_vector(self):
        return self.T.createVecRight()

    # ---- maps ----
    def expand(self, xr, w_vec):
        """w = T xr, then ghost update (w_vec: ghosted dolfinx PETSc vector)."""
        self.T.mult(xr, w_vec)
        w_vec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def restrict(self, b, br):
        """br = T^T b (b must be reverse-scatter assembled)."""
        self.T.multTranspose(b, br)

    def ptap(self, J, detached: bool = False):
        """J_r = T^T J T (``Jr``, kept: its nonzero pattern and the KSP's operators stay the same),
        as T^T (J T), two products. Why: about three times faster than PETSc's PtAP for the
        first (symbolic) product and faster for a repeat, with bitwise the same J_r
        (docs/design-notes.md, "The reduction J_r = T^T J T").

        ``detached``: J_r holds no reference to J (a PETSc product keeps its factors alive for
        its numeric phase, and J T is as large as J), so that J can be freed; each later
        reduction is then a new product whose values are copied into J_r."""
        if self.Jr is not None and not detached:
            J.matMult(self.T, result=self._JT)
            self.T.transposeMatMult(self._JT, result=self.Jr)
            return self.Jr
        JT = J.matMult(self.T)
        product = self.T.transposeMatMult(JT)
        if not detached:
            self._JT, self.Jr = JT, product
        elif self.Jr is None:
            self.Jr = product.duplicate(copy=True)
        else:
            product.copy(self.Jr, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        if detached:
            product.destroy()
            JT.destroy()
        self.Jr.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        return self.Jr

    def release(self) -> None:
        """Free J_r and the product J T kept for the next reduction."""
        for m in (self.Jr, self._JT):
            if m is not None:
                m.destroy()
        self.Jr = self._JT = None

    def gather_columns(self, xr):
        """All-gathered 1D array of the column part of a reduced vector."""
        loc = xr.getArray(readonly=True)[self.nnon:self.nnon + (self.cend - self.cstart)]
        return np.concatenate(self.comm.allgather(np.array(loc)))

    def gather_component(self, xr, comp):
        """(x, xi, value) for all nodes of non-H component comp, gathered on all ranks."""
        arr = xr.getArray(readonly=True)[:self.nnon].reshape(-1, self.bs - self.nh)[:, comp]
        data = np.column_stack([self.coords_own, arr])
        return np.concatenate(self.comm.allgather(data))
