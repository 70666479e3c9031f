r"""Marching in x: BDF2 (variable step, implicit Euler first step), Newton, step control.

x is time-like. With steps dx_n = x_{n+1} - x_n and omega = dx_n / dx_{n-1},
the variable-step BDF2 derivative of any station quantity y is

    y'_{n+1} ~ a0 y_{n+1} + hist,   a0 = (1 + 2 omega) / ((1 + omega) dx_n),
    hist = -(1 + omega)/dx_n y_n + omega^2 / ((1 + omega) dx_n) y_{n-1};

the first step is implicit Euler (a0 = 1/dx, hist = -y_0/dx). The same formula
gives h' in the mesh-motion term, so u, f, m and h are solved together, h as
the bordered unknown of the flux constraint. Every step is one Newton solve of
the whole column with the exact sparse Jacobian (jacobian.py) and a
step halving only to stay admissible (finite, h > 0, m > 0); Newton stops when the scaled
residual (max norm) is below ``numerics.newton_rtol``.

Step control (``numerics.dx`` unset): the local error of BDF2 is estimated from
the quadratic extrapolation y_p through the last three stations,
    LTE ~ c/(1 + c) (y_{n+1} - y_p),
    c = dx_n (dx_n + dx_{n-1}) / ((2 dx_n + dx_{n-1}) (dx_n + dx_{n-1} + dx_{n-2}))
(c = 2/9 for constant steps), measured in a dxi-weighted RMS norm per field
(u relative to the inlet mean velocity, f absolute, h relative) against
``numerics.rtol``; the next step is dx 0.9 err^(-1/3), within [0.2, 2] times
the last (ratio < 1 + sqrt 2 keeps variable BDF2 zero-stable).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse.linalg import splu

from ..errors import SolverError
from .column import Column
from .jacobian import ColouredJacobian

SAFETY = 0.9
GROW_MAX = 2.0
SHRINK_MIN = 0.2
LINE_SEARCH_HALVINGS = 10
ROUNDOFF_UPDATE = 1e-11  # scaled Newton update below which the iterate is converged (error after it ~1e-22)


@dataclass
class MarchResult:
    x: np.ndarray
    z: np.ndarray  # (stations, size)
    newton_iterations: int
    rejected_steps: int
    wall_time_s: float
    dx: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cpu_time_s: float | None = None  # processor time of the march (s)

    @property
    def steps(self) -> int:
        return len(self.x) - 1


def bdf_coefficients(dx: float, dx_prev: float | None):
    """(a0, c1, c2): y' ~ a0 y_{n+1} + c1 y_n + c2 y_{n-1} (Euler when dx_prev is None)."""
    if dx_prev is None:
        return 1.0 / dx, -1.0 / dx, 0.0
    w = dx / dx_prev
    return (1 + 2 * w) / ((1 + w) * dx), -(1 + w) / dx, w * w / ((1 + w) * dx)


def extrapolate(xs, zs, x_new):
    """Lagrange extrapolation through the given stations (1, 2 or 3 of them)."""
    out = np.zeros_like(zs[0])
    for i, (xi, zi) in enumerate(zip(xs, zs)):
        w = 1.0
        for j, xj in enumerate(xs):
            if j != i:
                w *= (x_new - xj) / (xi - xj)
        out = out + w * zi
    return out


class Newton:
    """Newton's method on one station; counts iterations; never raises on its own."""

    def __init__(self, col: Column, tol: float, max_it: int):
        self.col, self.tol, self.max_it = col, tol, max_it
        self.jac = ColouredJacobian(col)
        self.iterations = 0
        self.last_residual = None

    def admissible(self, z) -> bool:
        flds, h = self.col.split(z)
        if not np.isfinite(z).all():
            return False
        if h is not None and h <= 0:
            return False
        if "m" in flds and (flds["m"] <= 0).any():
            return False
        return True

    def update_norm(self, dz, z) -> float:
        """Max norm of a Newton update, u relative to the velocity scale, h to h, f and m as they are."""
        col = self.col
        d, hd = col.split(dz)
        _, h = col.split(z)
        parts = [np.max(np.abs(d["u"])) / col.u_scale] if "u" in d else []
        # (W, conservative transport, is left out: its continuity rows are linear in u, h and
        # W, so after any full step W follows u and h to round-off; its own round-off
        # floor, a0 h u eps, is far above ROUNDOFF_UPDATE on the short inlet steps)
        parts += [np.max(np.abs(d[k])) for k in (*col.species, "m") if k in d]
        if hd is not None:
            parts.append(abs(hd) / h)
        return max(parts)

    def solve(self, z0, a0, hist):
        z = z0.copy()
        for _ in range(self.max_it):
            J, R = self.jac(z, a0, hist)
            self.last_residual = R
            if not np.isfinite(R).all():
                return z, False
            rn = np.max(np.abs(R))
            if rn <= self.tol:
                return z, True
            try:
                dz = splu(J).solve(-R)
            except RuntimeError:  # singular factor
                return z, False
            self.iterations += 1
            if not np.isfinite(dz).all():
                return z, False
            # Damping only to stay admissible (finite residual, h > 0, m > 0): with the
            # exact Jacobian and a predictor start the full step is right, even when
            # the first one raises the residual norm (seen on near-equilibrium inlets).
            lam = 1.0
            for _ in range(LINE_SEARCH_HALVINGS):
                zt = z + lam * dz
                if self.admissible(zt):
                    Rt = self.col.residual(zt, a0, hist)
                    if np.isfinite(Rt).all():
                        break
                lam *= 0.5
            else:
                return z, False
            z = zt
            self.last_residual = Rt
            if np.max(np.abs(Rt)) <= self.tol:
                return z, True
            if lam == 1.0 and self.update_norm(dz, z) <= ROUNDOFF_UPDATE:
                # the update is at round-off level: the residual floor (large face
                # fluxes near the surface, a0 ~ 1/dx) is above tol; the iterate is converged
                return z, True
        return z, False

    def worst_field(self) -> str:
        """Name of the equation with the largest (or non-finite) residual, for messages."""
        R = self.last_residual
        if R is None:
            return "unknown"
        col = self.col
        nb = col.grid.n * col.nv
        bad = np.where(np.isfinite(R), np.abs(R), np.inf)
        i = int(np.argmax(bad))
        if i >= nb:
            return "h (volume-flux constraint)" if col.conservative else "h (mass-flux constraint)"
        cell, v = divmod(i, col.nv)
        what = {"u": "u (momentum)", "m": "overburden m", "w": "W (continuity)",
                **{k: f"{k} (species)" for k in col.species}}[col.names[v]]
        kind = "non-finite" if not np.isfinite(R[i]) else f"residual {R[i]:.2e}"
        return f"{what} in cell {cell + 1}/{col.grid.n} (xi = {col.grid.xi[cell]:.4f}, {kind})"


@dataclass(frozen=True)
class MarchSettings:
    """Step control and Newton tolerances of one march (``dx`` None: adaptive steps with ``rtol``;
    ``dx0``, ``dx_max``: first and largest adaptive step, default min(1e-4, L/10) and L/200)."""

    dx: float | None
    rtol: float
    newton_tol: float
    newton_max_it: int
    dx0: float = 1e-4
    dx_max: float | None = None

    @classmethod
    def of_case(cls, case, dx="case", rtol: float | None = None, dx_max: float | None = None) -> MarchSettings:
        """The case's numerics; ``dx`` (None: adaptive), ``rtol`` and ``dx_max`` override them (studies,
        the FEM's start)."""
        num = case.numerics
        return cls(dx=num.dx if dx == "case" else dx, rtol=num.rtol if rtol is None else rtol,
                   newton_tol=num.newton_rtol, newton_max_it=num.newton_max_it, dx_max=dx_max)


class Marcher:
    """Integrate the column equations from x = 0 to L."""

    def __init__(self, col: Column, z0: np.ndarray, L: float, settings: MarchSettings, log=None):
        self.col, self.z0, self.L = col, z0, L
        self.fixed_dx = settings.dx
        self.rtol = settings.rtol
        self.newton = Newton(col, settings.newton_tol, settings.newton_max_it)
        self.log = log or (lambda *_: None)
        self.dx0 = min(settings.dx0, L / 10)
        self.dx_max = settings.dx_max if settings.dx_max is not None else L / 200

    # -- error norm ------------------------------------------------------------
    def error_norm(self, e: np.ndarray, z: np.ndarray) -> float:
        col = self.col
        flds, h = col.split(e)
        _, hz = col.split(z)
        w = col.grid.dxi
        parts = []
        if "u" in flds:
            parts.append(math.sqrt(np.sum((flds["u"] / col.u_scale) ** 2 * w)))
        parts += [math.sqrt(np.sum(flds[k] ** 2 * w)) for k in col.species]
        if h is not None:
            parts.append(abs(h) / hz)
        return max(parts) / self.rtol

    # -- one step ----------------------------------------------------------------
    def try_step(self, xs, zs, dx):
        dx_prev = xs[-1] - xs[-2] if len(xs) >= 2 else None
        a0, c1, c2 = bdf_coefficients(dx, dx_prev)
        T = self.col.transported
        hist = c1 * T(zs[-1]) + (c2 * T(zs[-2]) if dx_prev is not None else 0.0)
        x_new = xs[-1] + dx
        pred = extrapolate(xs[-3:], zs[-3:], x_new)
        if not self.newton.admissible(pred):
            pred = zs[-1].copy()
        z, ok = self.newton.solve(pred, a0, hist)
        err = None
        if ok and len(xs) >= 3:
            d0, d1, d2 = dx, xs[-1] - xs[-2], xs[-2] - xs[-3]
            c = d0 * (d0 + d1) / ((2 * d0 + d1) * (d0 + d1 + d2))
            err = self.error_norm(c / (1 + c) * (z - pred), z)
        return z, ok, err

    def run(self) -> MarchResult:
        t0, c0 = time.perf_counter(), time.process_time()
        col = self.col
        xs, zs = [0.0], [self.z0.copy()]
        rejected = 0
        adaptive = self.fixed_dx is None
        if adaptive:
            dx = self.dx0
        else:
            nsteps = max(1, math.ceil(self.L / self.fixed_dx - 1e-9))
            dx = self.L / nsteps
        next_log = 0.1
        while xs[-1] < self.L * (1 - 1e-12):
            dx = min(dx, self.L - xs[-1])
            if adaptive and self.L - xs[-1] - dx < 0.05 * dx:
                dx = self.L - xs[-1]
            z, ok, err = self.try_step(xs, zs, dx)
            x_new = xs[-1] + dx
            if not ok:
                if adaptive and dx > 1e-12 * self.L:
                    rejected += 1
                    dx *= 0.25
                    continue
                raise SolverError(
                    f"marching: Newton did not converge at station x = {x_new:.6g} (step dx = {dx:.3g}) "
                    f"after {self.newton.max_it} iterations; worst equation: {self.newton.worst_field()}. "
                    "Try a smaller numerics.dx (or unset it for adaptive steps) or more cells (numerics.nxi)."
                )
            if adaptive and err is not None and err > 1.0:
                rejected += 1
                dx *= max(SHRINK_MIN, SAFETY * err ** (-1.0 / 3.0))
                continue
            self._check(z, x_new)
            xs.append(x_new)
            zs.append(z)
            if adaptive:
                fac = GROW_MAX if err is None or err == 0 else min(GROW_MAX, max(SHRINK_MIN, SAFETY * err ** (-1 / 3)))
                dx = min(dx * fac, self.dx_max)
            if x_new >= next_log * self.L - 1e-9 * self.L:
                _, h = col.split(z)
                hs = f"h = {h:.6g}, " if h is not None else ""
                self.log(f"  x = {x_new:9.4g} ({100 * x_new / self.L:3.0f} %): {hs}step {len(xs) - 1}, "
                         f"dx = {dx:.3g}, Newton iterations so far {self.newton.iterations}")
                while next_log * self.L <= x_new + 1e-9 * self.L:
                    next_log += 0.1
        xs_a = np.array(xs)
        return MarchResult(xs_a, np.array(zs), self.newton.iterations, rejected,
                           time.perf_counter() - t0, np.diff(xs_a), time.process_time() - c0)

    def _check(self, z, x):
        flds, h = self.col.split(z)
        for name, v in flds.items():
            if not np.isfinite(v).all():
                raise SolverError(f"marching: non-finite {name} at station x = {x:.6g}")
        if h is not None and not (np.isfinite(h) and h > 0):
            raise SolverError(f"marching: non-physical layer height h = {h} at station x = {x:.6g}")
