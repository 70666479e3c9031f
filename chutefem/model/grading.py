"""Geometric cell grading, shared by the FEM mesh and the marching grid.

A graded direction has n cells whose sizes form a geometric progression; ``grading``
is the ratio of the largest to the smallest cell.
"""

from __future__ import annotations

import numpy as np


def progression_ratio(n: int, grading: float, shrinking: bool = True) -> float:
    """The factor between successive cells: q^(n-1) = 1/grading (``shrinking``, the cells
    get smaller along the direction) or = grading (growing)."""
    return grading ** ((-1.0 if shrinking else 1.0) / max(n - 1, 1))


def geometric_sizes(n: int, grading: float) -> np.ndarray:
    """Unnormalised sizes q^j, j = 0 .. n-1, of n cells shrinking by ``grading`` overall."""
    return progression_ratio(n, grading) ** np.arange(n)
