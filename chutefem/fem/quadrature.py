"""Quadrature rules on the reference quadrilateral (x, xi) = [0, 1]^2, built once here.

One-dimensional rules are (points, weights) on [0, 1]; a cell rule is their tensor
product (x first, xi second: the mesh's reference axes are (x, xi), see
tests/test_fem_mms.py::test_mesh_reference_axes_align_with_x_and_xi). The forms use
them as custom ufl measures: the column rules (Gauss-Lobatto in x, at the Lagrange
nodes, so that a column-tested form is exact at every node column) and the box
scheme's node and midpoint rules.
"""

from __future__ import annotations

import numpy as np
import ufl

LOBATTO2 = (np.array([0.0, 1.0]), np.array([0.5, 0.5]))  # the two nodes of a Q1 cell
MIDPOINT = (np.array([0.5]), np.array([1.0]))


def gauss(n: int):
    """n-point Gauss-Legendre on [0, 1]."""
    g, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (g + 1.0), 0.5 * w


def lagrange_nodes(degree: int):
    """Gauss-Lobatto at the equispaced Lagrange nodes: trapezoid (Q1), Simpson (Q2)."""
    if degree == 1:
        return LOBATTO2
    if degree == 2:
        return np.array([0.0, 0.5, 1.0]), np.array([1.0, 4.0, 1.0]) / 6.0
    raise ValueError("column rule only for degree 1 and 2")  # pragma: no cover - schema: 1 or 2


def tensor(rule_x, rule_xi):
    """(points (n, 2), weights (n,)) of the product rule, x first."""
    (px, wx), (py, wy) = rule_x, rule_xi
    X, Y = np.meshgrid(px, py, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel()]), np.outer(wx, wy).ravel()


def measure(mesh, rule_x, rule_xi):
    """dx with the product rule (a custom rule: see newton.by_rule for how forms mixing
    several of them are assembled)."""
    pts, wts = tensor(rule_x, rule_xi)
    return ufl.Measure("dx", domain=mesh, metadata={"quadrature_rule": "custom", "quadrature_points": pts,
                                                   "quadrature_weights": wts})
