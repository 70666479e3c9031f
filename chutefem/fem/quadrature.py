"""Custom ufl measures from the 1D rules of model/quadrature.py.

The forms use them for the column rules (Gauss-Lobatto in x, at the Lagrange nodes,
so that a column-tested form is exact at every node column) and the box scheme's
node and midpoint rules.
"""

from __future__ import annotations

import ufl

from ..model.quadrature import tensor


def measure(mesh, rule_x, rule_xi):
    """dx with the product rule of ``rule_x`` (reference x) and ``rule_xi`` (a custom rule:
    see newton.by_rule for how forms mixing several of them are assembled)."""
    pts, wts = tensor(rule_x, rule_xi)
    return ufl.Measure("dx", domain=mesh, metadata={"quadrature_rule": "custom", "quadrature_points": pts,
                                                   "quadrature_weights": wts})
