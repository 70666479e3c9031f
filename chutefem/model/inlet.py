"""Inlet profiles u0(y), f0_i(y) and the fluxes they carry.

Profiles are plain numpy callables of the height y in [0, h0] (physical, in
grain diameters), shared by every solver so that all of them start from the
same data. The fractions are those of the solved species (every species but the
lightest, whose fraction is the remainder; the binary's heavy fraction f0). The
mass flux Q and the solved species' mass fluxes are evaluated by high-order
quadrature of the profiles themselves.

- ``linear``: u0 = u_b + 2 (U - u_b) y / h0 (mean U; the paper's default).
- ``bagnold``: u0 = u_b + (U - u_b) (5/3) [1 - (1 - y/h0)^(3/2)] (mean U).
- ``table``: a C1 shape-preserving (PCHIP) interpolant of the CSV points,
  extended with constant values outside the tabulated range. The paper fits a
  smooth function to DEM data; PCHIP passes through the data without
  overshoot, which is the safer choice for measured profiles. A table of a
  mixture's fractions (one column per species) interpolates every column so and
  divides by their sum (``MixtureTable``): each fraction stays in [0, 1] and they
  sum to 1 at every height, not only at the tabulated ones.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from . import quadrature
from .physics import Laws

Profile = Callable[[np.ndarray], np.ndarray]


class TableProfile:
    """The PCHIP interpolant of tabulated points (``data``: rows y, value, y increasing), constant
    beyond their range; callable on y, with its derivative."""

    def __init__(self, data: np.ndarray):
        data = np.asarray(data, dtype=float)
        self._interp = PchipInterpolator(data[:, 0], data[:, 1], extrapolate=False)
        self.y_first, self.y_last = float(data[0, 0]), float(data[-1, 0])
        self._v0, self._v1 = data[0, 1], data[-1, 1]

    def __call__(self, y):
        y = np.asarray(y, dtype=float)
        out = self._interp(np.clip(y, self.y_first, self.y_last))
        return np.where(y < self.y_first, self._v0, np.where(y > self.y_last, self._v1, out))

    def derivative(self, y):
        """d/dy of the profile (0 beyond the table's range, where it is constant)."""
        y = np.asarray(y, dtype=float)
        inside = (y >= self.y_first) & (y <= self.y_last)
        return np.where(inside, self._interp.derivative()(np.clip(y, self.y_first, self.y_last)), 0.0)


class MixtureTable:
    """Tabulated fractions of every species (``data``: rows y, f_1, ..., f_N, y increasing), each column
    interpolated by PCHIP (``TableProfile``) and the interpolants divided by their sum; ``fraction(i)``
    is species i's profile, a callable on y with its derivative."""

    def __init__(self, data: np.ndarray):
        data = np.asarray(data, dtype=float)
        self.columns = [TableProfile(data[:, [0, i]]) for i in range(1, data.shape[1])]

    def fraction(self, i: int) -> FractionProfile:
        return FractionProfile(self, i)

    def values(self, y):
        """(the interpolants of every column at y, their sum)."""
        p = [c(y) for c in self.columns]
        return p, sum(p[1:], p[0])


class FractionProfile:
    """Species ``i``'s fraction of a MixtureTable: p_i / sum_j p_j, and its derivative in y."""

    def __init__(self, table: MixtureTable, i: int):
        self.table, self.i = table, i

    def __call__(self, y):
        p, total = self.table.values(y)
        return p[self.i] / total

    def derivative(self, y):
        p, total = self.table.values(y)
        dp = [c.derivative(y) for c in self.table.columns]
        return (dp[self.i] * total - p[self.i] * sum(dp[1:], dp[0])) / total**2


def linear_velocity(mean: float, slip: float, h0: float) -> Profile:
    """u0 = u_b + 2 (U - u_b) y / h0: mean U over [0, h0]."""
    return lambda y: slip + 2.0 * (mean - slip) * np.asarray(y, float) / h0


def bagnold_velocity_profile(mean: float, slip: float, h0: float) -> Profile:
    """u0 = u_b + (U - u_b) (5/3) [1 - (1 - y/h0)^(3/2)]: Bagnold-shaped with mean U."""
    return lambda y: slip + (mean - slip) * _bagnold_shape(np.asarray(y, float) / h0)


def uniform_fraction(value: float) -> Profile:
    """f0 = f_T at every height."""
    return lambda y: np.full_like(np.asarray(y, float), value)


@dataclass(frozen=True)
class InletState:
    """The inlet data of a case, in physical coordinates: the layer height h0, the velocity u0(y)
    and the solved species' fractions f0_i(y) (``fractions``, None for a monodisperse flow), the
    base slip, and the shapes they were built from (``velocity_shape`` linear | bagnold | table,
    with its ``mean``; ``fraction_shape`` uniform | table), which their derivatives with respect to
    the data need (``inlet_tangent``)."""

    h0: float
    u: Profile
    fractions: tuple[Profile, ...] | None
    slip: float
    velocity_shape: str = "linear"
    mean: float | None = None
    fraction_shape: str | None = None

    def column_quadrature(self, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
        """Gauss points and weights on [0, h0], composite over 8 panels."""
        return quadrature.composite(np.linspace(0.0, self.h0, 9), quadrature.legendre(n // 8))

    def fluxes(self, laws: Laws, n: int = 400) -> tuple[float, tuple[float, ...] | None]:
        """(Q, Q_species): the total mass flux phi int rho u dy and the solved species' mass fluxes
        phi r_i int f_i u dy (None for a monodisperse flow)."""
        y, w = self.column_quadrature(n)
        u = self.u(y)
        if self.fractions is None:
            return float(laws.phi * np.dot(w, u)), None
        f = [fk(y) for fk in self.fractions]
        Q = laws.phi * np.dot(w, laws.rho(f) * u)
        return float(Q), tuple(float(laws.phi * r * np.dot(w, fk * u)) for r, fk in zip(laws.ratios, f))


@dataclass(frozen=True)
class InletTangent:
    """The derivative of the inlet data with respect to one datum, at fixed xi = y/h0 (the
    FEM imposes u0(xi h0), f0_i(xi h0) at the inlet nodes xi): dh0, the base slip's, and those of
    u0 and the solved species' f0_i as functions of xi (``fractions`` None for a monodisperse flow)."""

    h0: float
    slip: float
    u: Profile
    fractions: tuple[Profile, ...] | None


def _bagnold_shape(xi):
    return (5.0 / 3.0) * (1.0 - (1.0 - np.clip(np.asarray(xi, float), 0.0, 1.0)) ** 1.5)


INLET_DATA = ("height", "mean", "slip", "fraction")  # what inlet_tangent differentiates with respect to


def inlet_tangent(st: InletState, datum: str | None, species: int = 0) -> InletTangent:
    """d/d(datum) of the inlet data ``st`` (``datum`` one of INLET_DATA: h0, the mean velocity U, the
    base slip u_b, the uniform fraction of the solved species number ``species`` (the reference,
    the remainder, absorbing the change); None: zero, a parameter that is no inlet datum).

    The linear and Bagnold profiles are functions of y/h0: at fixed xi they do not move with h0;
    a table is a function of y, so it moves by xi u0'(xi h0) per unit h0 (a table that ends at
    y = h0 has no derivative there: the parameters module refuses that case)."""
    zero = lambda xi: np.zeros_like(np.asarray(xi, float))
    h0, n = st.h0, len(st.fractions) if st.fractions is not None else None
    du, dh0, dslip = zero, 0.0, 0.0
    df = None if n is None else [zero] * n
    if datum == "height":
        dh0 = 1.0
        if st.velocity_shape == "table":
            du = lambda xi: np.asarray(xi, float) * st.u.derivative(np.asarray(xi, float) * h0)
        if n is not None and st.fraction_shape == "table":
            df = [_moved_with_h0(f, h0) for f in st.fractions]
    elif datum == "mean":  # u0 = u_b + (U - u_b) shape(xi)
        du = (lambda xi: 2.0 * np.asarray(xi, float)) if st.velocity_shape == "linear" else _bagnold_shape
    elif datum == "slip":
        dslip = 1.0
        if st.velocity_shape == "linear":
            du = lambda xi: 1.0 - 2.0 * np.asarray(xi, float)
        elif st.velocity_shape == "bagnold":
            du = lambda xi: 1.0 - _bagnold_shape(xi)
    elif datum == "fraction":
        df[species] = lambda xi: np.ones_like(np.asarray(xi, float))
    elif datum is not None:
        raise ValueError(f"inlet datum {datum!r} is not one of {INLET_DATA}")
    return InletTangent(h0=dh0, slip=dslip, u=du, fractions=None if df is None else tuple(df))


def _moved_with_h0(f: Profile, h0: float) -> Profile:
    """d/dh0 at fixed xi of a profile of y, f(xi h0): xi f'(xi h0)."""
    return lambda xi: np.asarray(xi, float) * f.derivative(np.asarray(xi, float) * h0)
