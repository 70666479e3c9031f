"""Custom ufl measures from the 1D rules of model/quadrature.py.

The forms use them for the column rules (Gauss-Lobatto in x, at the Lagrange nodes,
so that a column-tested form is exact at every node column) and the box scheme's
node and midpoint rules.

A rule whose points share one reference coordinate (a one-point rule, or the nodes of a cell's
end in x) gets one more point, of weight zero, inside the cell (GHOST_POINT). Why: FFCx 0.11
computes whatever is constant over a rule's points (there, a basis function's table) once per
kernel, in one scope that every rule of the kernel then reads by expression: a second rule
evaluating the same expression at other points takes the first rule's value. A form mixing
such rules (the box scheme's: a cell's downstream end, its midpoint in xi, the Gauss rule of
the momentum terms) assembled wrongly as one form (by 1e-2 relative; tests/test_forms_one_pass.py
shows the bug on two one-point rules). With the zero-weight point no table is constant over a
rule's points, each rule computes its own values, and the residual and Jacobian assemble in one
pass per form: the same values as one form per rule to round-off, 78 against 90 ms for a box
residual at 1000 x 100 and 0.31 against 0.46 s for its Jacobian.
"""

from __future__ import annotations

import numpy as np
import ufl

from ..model.quadrature import tensor

GHOST_POINT = np.array([[0.3183098861837907, 0.7071067811865476]])  # inside the cell, off every rule's lines


def measure(mesh, rule_x, rule_xi):
    """dx with the product rule of ``rule_x`` (reference x) and ``rule_xi`` (a custom rule),
    with GHOST_POINT of weight zero where all its points share a coordinate."""
    pts, wts = tensor(rule_x, rule_xi)
    if np.unique(pts[:, 0]).size == 1 or np.unique(pts[:, 1]).size == 1:
        pts, wts = np.vstack([pts, GHOST_POINT]), np.append(wts, 0.0)
    return ufl.Measure("dx", domain=mesh, metadata={"quadrature_rule": "custom", "quadrature_points": pts,
                                                   "quadrature_weights": wts})
