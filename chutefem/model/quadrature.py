"""One-dimensional quadrature rules (numpy), built once here.

A rule is (points, weights). ``legendre`` is Gauss-Legendre on [-1, 1]; ``gauss`` the
same on [0, 1]; ``on_interval`` and ``composite`` map a reference rule onto intervals.
The FEM's cell rules are tensor products of two rules on [0, 1] (x first, xi second:
the mesh's reference axes are (x, xi), see
tests/test_fem_mms.py::test_mesh_reference_axes_align_with_x_and_xi); fem/quadrature.py
turns them into ufl measures.
"""

from __future__ import annotations

import numpy as np

LOBATTO2 = (np.array([0.0, 1.0]), np.array([0.5, 0.5]))  # the two nodes of a Q1 cell (trapezoid)
MIDPOINT = (np.array([0.5]), np.array([1.0]))
DOWNSTREAM = (np.array([1.0]), np.array([1.0]))  # the cell's end in x: backward Euler in x (fem/box.py)
UPSTREAM = (np.array([0.0]), np.array([1.0]))  # the cell's start in x: the inlet column's forward difference


def legendre(n: int):
    """n-point Gauss-Legendre on [-1, 1]."""
    return np.polynomial.legendre.leggauss(n)


def gauss(n: int):
    """n-point Gauss-Legendre on [0, 1]."""
    g, w = legendre(n)
    return 0.5 * (g + 1.0), 0.5 * w


def on_interval(a, b, rule):
    """A rule on [-1, 1] mapped onto [a, b] (a, b may be arrays that broadcast against it)."""
    x, w = rule
    return 0.5 * (b - a) * x + 0.5 * (a + b), 0.5 * (b - a) * w


def composite(edges, rule):
    """A rule on [-1, 1] repeated on every panel [edges[i], edges[i + 1]]: (points, weights)."""
    parts = [on_interval(a, b, rule) for a, b in zip(edges[:-1], edges[1:])]
    return np.concatenate([p for p, _ in parts]), np.concatenate([w for _, w in parts])


def lagrange_nodes(degree: int):
    """Gauss-Lobatto at the equispaced Lagrange nodes on [0, 1]: trapezoid (Q1), Simpson (Q2)."""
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
