r"""Exact sparse Jacobian of a column residual by coloured complex-step differentiation.

For an analytic residual R, Im R(z + i eps e) / eps = J e to machine precision
for any eps (no subtraction, hence no truncation or cancellation error; eps =
1e-30). The cell equations couple cells at most ``stencil_radius`` = 2 apart,
so columns whose cells differ by 5 or more share no row: one perturbation
direction per colour (cell mod 5, field) recovers all their entries at once.
(Conservative transport's W, which continuity ties to every cell below, is
an auxiliary unknown per cell for exactly this reason: the pattern stays
within the radius.) That is 5 nv + 1 residual evaluations (the +1 perturbs the bordered unknown h,
whose column is dense), done as ONE batched complex residual call.

The constraint row (phi h sum rho u dxi / Q - 1; conservative: h sum u dxi / Q_V - 1)
depends on every cell, so it
is not recovered by the colouring: its cell entries are exact closed forms
(Column.constraint_gradient) and its h entry comes from the h column.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

EPS = 1e-30


class ColouredJacobian:
    def __init__(self, column):
        self.col = column
        N, nv, r = column.grid.n, column.nv, column.stencil_radius
        period = 2 * r + 1
        ncol = min(period, N) * nv
        nb = N * nv
        rows_c, cols_c = [], []
        directions = np.zeros((ncol + (1 if column.has_h else 0), column.size))
        for c in range(ncol):
            cell0, v = divmod(c, nv)
            cells = np.arange(cell0, N, period)
            cols = cells * nv + v
            directions[c, cols] = 1.0
            rr, cc = [], []
            for k, colidx in zip(cells, cols):
                lo, hi = max(0, k - r), min(N - 1, k + r)
                rows = np.arange(lo * nv, (hi + 1) * nv)
                rr.append(rows)
                cc.append(np.full(rows.size, colidx))
            rows_c.append(np.concatenate(rr))
            cols_c.append(np.concatenate(cc))
        self.rows_c, self.cols_c = rows_c, cols_c
        self.nb, self.ncol = nb, ncol
        if column.has_h:
            directions[ncol, -1] = 1.0
        self.directions = directions
        # the assembled pattern, in a fixed order
        r_all = list(rows_c)
        c_all = list(cols_c)
        n = column.size
        if column.has_h:
            r_all += [np.arange(n), np.full(nb, n - 1)]  # h column (all rows), constraint row
            c_all += [np.full(n, n - 1), np.arange(nb)]
        self.rows = np.concatenate(r_all)
        self.cols = np.concatenate(c_all)
        # the CSC arrays of that pattern (permutation of the values, indices, indptr), once: each call
        # then only permutes its values (each column is in one colour, whose cells' row ranges are
        # apart, and the colours' rows miss the h column and the constraint row: no entry repeats, so
        # this is the matrix a COO -> CSC conversion would build)
        pattern = sp.csc_matrix((np.arange(1.0, self.rows.size + 1.0), (self.rows, self.cols)), shape=(n, n))
        assert pattern.nnz == self.rows.size, "the coloured Jacobian's pattern repeats an entry"
        self.csc = (pattern.data.astype(np.int64) - 1, pattern.indices, pattern.indptr)

    def __call__(self, z, a0, hist) -> tuple[sp.csc_matrix, np.ndarray]:
        """(J, R): the sparse Jacobian at z and the real residual (from the same call)."""
        zc = z[None, :] + 1j * EPS * self.directions
        Rc = self.col.residual(zc, a0, hist)
        D = Rc.imag / EPS
        R = Rc[0].real
        data = [D[c, self.rows_c[c]] for c in range(self.ncol)]
        if self.col.has_h:
            data += [D[self.ncol], self.col.constraint_gradient(z)]
            # the colouring rows never include the constraint row (index nb), so no overlap
        n = self.col.size
        perm, indices, indptr = self.csc
        return sp.csc_matrix((np.concatenate(data)[perm], indices, indptr), shape=(n, n)), R
