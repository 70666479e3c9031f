"""Tangent predictor of the continuation in the density ratio: J dx/dr = -dR/dr at a converged state.

A continuation step that restarts Newton from the last converged state starts an O(dr)
distance from the next solution; the tangent start is O(dr^2) away. Measured on the r
continuation of r = 5 (125 x 25, graded 10 in xi and x, steps grown 1.5x after easy ones):
70 Newton iterations to r = 4.8 with the tangent, 105 without (4-8 per step against 8-11).
The linear solve reuses the stage's last factorisation (the exact Jacobian, applied matrix
free, preconditioned by it: the Newton solver's own KSP). dR/dr is a central difference in r
at fixed x (R is smooth in r: rho, the segregation coefficient and the flux are polynomial
in it, mu(I) algebraic): its error, ~1e-10 relative, is far below what a predictor needs.
"""

from __future__ import annotations

import numpy as np

DR_RELATIVE = 1e-6  # the difference step in r, relative to r


def residual_derivative(pb, x):
    """dR/dr at the reduced state x (a new vector; Dirichlet rows 0: x - x_D does not depend on r)."""
    nw, r0 = pb.newton, pb.r
    dr = DR_RELATIVE * r0
    plus, minus = x.duplicate(), x.duplicate()
    try:
        pb.set_r(r0 + dr)
        nw._F(None, x, plus)
        pb.set_r(r0 - dr)
        nw._F(None, x, minus)
    finally:
        pb.set_r(r0)
    plus.axpy(-1.0, minus)
    plus.scale(1.0 / (2.0 * dr))
    plus.getArray()[nw.bc_idx] = 0.0
    minus.destroy()
    return plus


def tangent(pb, x):
    """dx/dr at the converged state x of ``pb`` (at pb.r): solves J t = -dR/dr with the Newton
    solver's KSP (its last factors). None if that solve fails."""
    nw = pb.newton
    b = residual_derivative(pb, x)
    b.scale(-1.0)
    nw.assemble_jacobian(x)
    ksp = nw.snes.getKSP()
    t = x.duplicate()
    ksp.solve(b, t)
    ok = ksp.getConvergedReason() > 0 and np.isfinite(t.norm())
    b.destroy()
    return t if ok else None


def predicted_start(pb, x, t, dr: float):
    """x + dr t, shortened by the fraction-to-the-boundary rule (h and m stay positive) and held
    above the logit floor, as a Newton step would be."""
    y = t.copy()
    y.scale(-dr)           # the limiter acts on the step y of x -> x - y
    nw = pb.newton
    nw.floor_logit(x, y)
    nw._keep_positive(x, y)
    start = x.copy()
    start.axpy(-1.0, y)
    y.destroy()
    return start
