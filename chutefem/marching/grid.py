r"""Cell-centred finite-volume cells across the layer, xi = y/h in [0, 1].

N cells with faces 0 = xi_{1/2} < ... < xi_{N+1/2} = 1. A geometric grading
toward the free surface is available: with ``grading`` g >= 1 (ratio of the
base-most to the surface-most cell height) the widths are
dxi_j = dxi_1 q^{j-1}, q = g^{-1/(N-1)}. For fixed g this is a smooth map of a
uniform grid, so refinement at fixed g keeps second-order accuracy.

Weights held here (all depend on the grid only, computed once):

- ``dxi`` cell widths, ``xi`` centres, ``faces``;
- ``dface`` distance between the centres either side of each interior face;
- ``d3_u``: three-point (second-order, non-uniform) first-derivative weights
  at the cell centres, used by the momentum mesh-motion term xi h'/h u_xi and
  for gd in the output; the base node (xi = 0, u = u_b) is part of the stencil
  of cell 1, the surface cell is one-sided from below.
- quadrature: the midpoint rule, int_0^1 g dxi = sum_j g_j dxi_j, is THE
  quadrature of this discretisation: the flux constraint is imposed with it and
  every column integral is measured with it (so the measured flux error is the
  solver's residual, not a quadrature mismatch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.grading import geometric_sizes


def _three_point_weights(x0: float, nodes: np.ndarray) -> np.ndarray:
    """Weights w with sum w_k g(nodes_k) = g'(x0) exactly for quadratics."""
    a, b, c = nodes
    return np.array([
        (2 * x0 - b - c) / ((a - b) * (a - c)),
        (2 * x0 - a - c) / ((b - a) * (b - c)),
        (2 * x0 - a - b) / ((c - a) * (c - b)),
    ])


@dataclass(frozen=True)
class XiGrid:
    faces: np.ndarray  # N + 1
    xi: np.ndarray  # N cell centres
    dxi: np.ndarray  # N widths
    dface: np.ndarray  # N - 1: xi_{j+1} - xi_j
    d3_u_idx: np.ndarray  # (N, 3) indices into [u_b, u_1..u_N] (0 = base node)
    d3_u_w: np.ndarray  # (N, 3)

    @property
    def n(self) -> int:
        return self.xi.size

    def integrate(self, g):
        """Midpoint rule int_0^1 g dxi over the cells (g: cell values, last axis)."""
        return np.asarray(g) @ self.dxi

    def ddxi_u_batched(self, u, ub):
        """du/dxi at the centres, base node u(0) = ub in the stencil (u: (..., N))."""
        base = np.full(u.shape[:-1] + (1,), ub, dtype=u.dtype)
        ext = np.concatenate([base, u], axis=-1)
        return np.sum(ext[..., self.d3_u_idx] * self.d3_u_w, axis=-1)


def make_grid(n: int, grading: float = 1.0) -> XiGrid:
    """N = n cells graded towards the surface by ``grading`` (largest over smallest)."""
    if grading == 1.0:
        dxi = np.full(n, 1.0 / n)
    else:
        dxi = geometric_sizes(n, grading)
        dxi /= dxi.sum()
    faces = np.concatenate([[0.0], np.cumsum(dxi)])
    faces[-1] = 1.0
    return grid_of_faces(faces, dxi)


def grid_of_faces(faces: np.ndarray, dxi: np.ndarray | None = None) -> XiGrid:
    """The cells between the given faces 0 = xi_{1/2} < ... < xi_{N+1/2} = 1 (e.g. a mesh file's rows);
    ``dxi``: their widths, when known more exactly than the differences of the faces."""
    faces = np.asarray(faces, float)
    n = faces.size - 1
    if n < 3:
        raise InputError(f"numerics.nxi = {n}: the marching solver needs at least 3 cells across the layer "
                         "(its three-point differences); use nxi >= 3")
    dxi = np.diff(faces) if dxi is None else dxi
    xi = 0.5 * (faces[:-1] + faces[1:])
    # u: nodes [0 (base), xi_1, ..., xi_N]; index k into that extended array
    xnodes_u = np.concatenate([[0.0], xi])
    idx_u = np.empty((n, 3), dtype=int)
    w_u = np.empty((n, 3))
    for j in range(n):
        k = j + 1  # position of cell j in the extended array
        ku = np.array([k - 1, k, k + 1]) if k + 1 <= n else np.array([k - 2, k - 1, k])
        idx_u[j], w_u[j] = ku, _three_point_weights(xi[j], xnodes_u[ku])
    return XiGrid(faces, xi, dxi, np.diff(xi), idx_u, w_u)
