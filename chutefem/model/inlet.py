"""Inlet profiles u0(y), f0(y) and the fluxes they carry.

Profiles are plain numpy callables of the height y in [0, h0] (physical, in
grain diameters), shared by every solver so that all of them start from the
same data. The mass flux Q and the heavy-species mass flux Q_H are evaluated by
high-order quadrature of the profiles themselves.

- ``linear``: u0 = u_b + 2 (U - u_b) y / h0 (mean U; the paper's default).
- ``bagnold``: u0 = u_b + (U - u_b) (5/3) [1 - (1 - y/h0)^(3/2)] (mean U).
- ``table``: a C1 shape-preserving (PCHIP) interpolant of the CSV points,
  extended with constant values outside the tabulated range. The paper fits a
  smooth function to DEM data; PCHIP passes through the data without
  overshoot, which is the safer choice for measured profiles.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..schema import Case
from ..tables import read_table
from . import quadrature
from .physics import Laws

Profile = Callable[[np.ndarray], np.ndarray]


class _TableProfile:
    """The PCHIP interpolant of a table, constant beyond its range; callable on y, with its derivative."""

    def __init__(self, path, lo, hi):
        data = read_table(path, "value", lo, hi)
        self._interp = PchipInterpolator(data[:, 0], data[:, 1], extrapolate=False)
        self._y0, self._y1, self._v0, self._v1 = data[0, 0], data[-1, 0], data[0, 1], data[-1, 1]

    def __call__(self, y):
        y = np.asarray(y, dtype=float)
        out = self._interp(np.clip(y, self._y0, self._y1))
        return np.where(y < self._y0, self._v0, np.where(y > self._y1, self._v1, out))

    def derivative(self, y):
        """d/dy of the profile (0 beyond the table's range, where it is constant)."""
        y = np.asarray(y, dtype=float)
        inside = (y >= self._y0) & (y <= self._y1)
        return np.where(inside, self._interp.derivative()(np.clip(y, self._y0, self._y1)), 0.0)


def _table_profile(path, lo, hi) -> Profile:
    return _TableProfile(path, lo, hi)


@dataclass(frozen=True)
class InletState:
    """The inlet data of a case, in physical coordinates."""

    h0: float
    u: Profile
    f: Profile | None  # None for a monodisperse flow
    slip: float

    def column_quadrature(self, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
        """Gauss points and weights on [0, h0], composite over 8 panels."""
        return quadrature.composite(np.linspace(0.0, self.h0, 9), quadrature.legendre(n // 8))

    def fluxes(self, laws: Laws, n: int = 400) -> tuple[float, float | None]:
        """(Q, Q_H): total mass flux phi*int rho u dy and heavy flux phi*r*int f u dy."""
        y, w = self.column_quadrature(n)
        u = self.u(y)
        if self.f is None:
            return float(laws.phi * np.dot(w, u)), None
        f = self.f(y)
        Q = laws.phi * np.dot(w, laws.rho(f) * u)
        QH = laws.phi * laws.r * np.dot(w, f * u)
        return float(Q), float(QH)


def inlet_state(case: Case) -> InletState:
    h0 = case.inlet.height
    ub = case.base.slip_velocity
    vel = case.inlet.velocity
    if vel.profile == "linear":
        U = vel.mean
        u = lambda y: ub + 2.0 * (U - ub) * np.asarray(y, float) / h0
    elif vel.profile == "bagnold":
        U = vel.mean
        u = lambda y: ub + (U - ub) * (5.0 / 3.0) * (1.0 - (1.0 - np.clip(np.asarray(y, float) / h0, 0, 1)) ** 1.5)
    else:
        u = _table_profile(vel.file, 0.0, np.inf)
    f = None
    conc = case.inlet.concentration
    if conc is not None:
        if conc.profile == "uniform":
            fv = conc.value
            f = lambda y: np.full_like(np.asarray(y, float), fv)
        else:
            f = _table_profile(conc.file, 0.0, 1.0)
    return InletState(h0=h0, u=u, f=f, slip=ub)


def inlet_fluxes(case: Case, n: int = 400) -> tuple[float, float | None]:
    """(Q, Q_H) of the case's inlet (InletState.fluxes)."""
    return inlet_state(case).fluxes(case.laws(), n)


@dataclass(frozen=True)
class InletTangent:
    """The derivative of the inlet data with respect to one parameter, at fixed xi = y/h0 (the
    FEM imposes u0(xi h0), f0(xi h0) at the inlet nodes xi): dh0, the base slip's, and those of
    u0 and f0 as functions of xi (f None for a monodisperse flow)."""

    h0: float
    slip: float
    u: Profile
    f: Profile | None


def _bagnold_shape(xi):
    return (5.0 / 3.0) * (1.0 - (1.0 - np.clip(np.asarray(xi, float), 0.0, 1.0)) ** 1.5)


def inlet_tangent(case: Case, key: str) -> InletTangent:
    """d/d(key) of the inlet data of ``case`` (zero for a key that is not inlet or base data).

    The linear and Bagnold profiles are functions of y/h0: at fixed xi they do not move with h0;
    a table is a function of y, so it moves by xi u0'(xi h0) per unit h0 (model/parameters.py
    refuses inlet.height when a table ends at y = h0, where that derivative jumps)."""
    zero = lambda xi: np.zeros_like(np.asarray(xi, float))
    st = inlet_state(case)
    h0, vel, conc = st.h0, case.inlet.velocity, case.inlet.concentration
    binary = st.f is not None
    du, df, dh0, dslip = zero, zero if binary else None, 0.0, 0.0
    if key == "inlet.height":
        dh0 = 1.0
        if vel.profile == "table":
            du = lambda xi: np.asarray(xi, float) * st.u.derivative(np.asarray(xi, float) * h0)
        if binary and conc.profile == "table":
            df = lambda xi: np.asarray(xi, float) * st.f.derivative(np.asarray(xi, float) * h0)
    elif key == "inlet.velocity.mean":  # u0 = u_b + (U - u_b) shape(xi)
        du = (lambda xi: 2.0 * np.asarray(xi, float)) if vel.profile == "linear" else _bagnold_shape
    elif key == "base.slip_velocity":
        dslip = 1.0
        if vel.profile == "linear":
            du = lambda xi: 1.0 - 2.0 * np.asarray(xi, float)
        elif vel.profile == "bagnold":
            du = lambda xi: 1.0 - _bagnold_shape(xi)
    elif key == "inlet.concentration.value":
        df = lambda xi: np.ones_like(np.asarray(xi, float))
    return InletTangent(h0=dh0, slip=dslip, u=du, f=df)
