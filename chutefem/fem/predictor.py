"""Tangent predictor of the continuation in the density ratio: J dx/dr = -dR/dr at a converged state.

A continuation step that restarts Newton from the last converged state starts an O(dr) distance
from the next solution; the tangent start is O(dr^2) away, and the steps take fewer Newton
iterations. The linear solve is the solver's ``linear_solve`` (J_r at the state, preconditioned by
the last factors). dR/dr is a central difference in r at fixed x (R is smooth in r: rho, the
segregation coefficient and the flux are polynomial in it, mu(I) algebraic): its error, ~1e-10
relative, is far below what a predictor needs.
"""

from __future__ import annotations

import numpy as np

from .newton import NewtonSolver

DR_RELATIVE = 1e-6  # the difference step in r, relative to r


def residual_derivative(nw: NewtonSolver, x):
    """dR/dr at the reduced state x (a new vector; Dirichlet rows 0: x - x_D does not depend on r)."""
    pb = nw.problem
    r0 = pb.r
    dr = DR_RELATIVE * r0
    plus, minus = x.duplicate(), x.duplicate()
    try:
        pb.set_r(r0 + dr)
        pb.residual(x, plus)
        pb.set_r(r0 - dr)
        pb.residual(x, minus)
    finally:
        pb.set_r(r0)
    plus.axpy(-1.0, minus)
    plus.scale(1.0 / (2.0 * dr))
    plus.getArray()[pb.bc_idx] = 0.0
    minus.destroy()
    return plus


def tangent(nw: NewtonSolver, x):
    """dx/dr at the converged state x of the solver ``nw`` (its state, at its problem's r): J t = -dR/dr.
    None if that solve fails."""
    b = residual_derivative(nw, x)
    b.scale(-1.0)
    try:
        t = nw.linear_solve(b)
    except RuntimeError:
        return None
    finally:
        b.destroy()
    return t if np.isfinite(t.norm()) else None


def predicted_start(nw: NewtonSolver, x, t, dr: float):
    """x + dr t, shortened by the solver's step limits (h and m stay positive, g above the logit
    floor), as a Newton step would be."""
    y = t.copy()
    y.scale(-dr)  # the limits act on the step y of x -> x - y
    nw.limiter(x, y)
    start = x.copy()
    start.axpy(-1.0, y)
    y.destroy()
    return start
