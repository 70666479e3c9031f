"""Cells across the layer that carry the inlet profiles' mass flux (``numerics.resolve_inlet``).

The FEM imposes the inlet profiles as nodal values, and every column carries the flux
of that discrete inlet column (problem.ChuteProblem.flux). A profile that bends within
a cell is then a different inlet (a near-plug table whose sheared base layer lies inside the
first cell carries noticeably less mass flux in its discrete column than the profile).

Cells graded geometrically towards the base are not the answer: the flux error is not
monotone in that grading, because what matters is where nodes fall relative to the bend of
the profile, not the size of the base cell, and slow growth takes the cells of the surface
layer away (docs/design-notes.md has the figures). So the cells are placed where the profile bends: node density

    n(xi) = max[(1 - w) n_graded(xi), w N |q''|^(1/3) / int |q''|^(1/3)],

q = rho u the mass-flux integrand (rho = 1 + sum (r_i - 1) f_i) (|q''|^(1/3) equidistributes the flux
error of linear interpolation, sum over cells of dxi^3 |q''| / 12), n_graded the density of
the surface-graded cells, the density kept from falling faster than GRADATION per cell.
The blend w is the smallest of BLENDS that brings the discrete column's mass flux to
INLET_FLUX_TARGET of the profile's (else the best one); w = 0 (no change, the graded cells
exactly) whenever they already do, as for every linear or uniform inlet (interpolated
exactly), and whenever the blend does not cut the error MIN_GAIN times: a smooth
profile's interpolation error is O(nxi^-2) wherever the cells go (Bagnold: 3.2e-4 at 25
uniform cells, 2.9e-4 with w = 0.5; 1.3e-4 at 50 graded 10, 9.6e-5 with w = 0.3, for a
surface cell 14 % larger), a discretisation error, not a different inlet. The maximum
(rather than a sum) takes the cells for the bend from where the graded ones are largest
(near-plug, 50 graded 10: error 5.7e-3 -> 2.9e-5 at w = 0.05; the bend takes ~11 cells, most
of them the graded transition, and the surface cell grows 0.127 -> 0.163 d).
What is still unresolved keeps the run's warning (runs/summary.inlet_warnings).
"""

from __future__ import annotations

import numpy as np

from ..model.chute import ChuteModel
from ..model.inlet import InletState, InletTangent
from ..model.physics import mixture_density
from .discretisation import Discretisation

INLET_FLUX_TARGET = 1e-4
BLENDS = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
GRADATION = 1.3   # the density may fall by at most this factor per cell (neighbouring cells: <= ~1.6)
FINE = 4000       # points of the fine grid in xi on which the density is built
MIN_GAIN = 10.0   # short of the target, a blend is kept only if it cuts the flux error this much


def column_integrals(u_at, s_at, disc: Discretisation, edges) -> tuple:
    """(int_0^1 u_I dxi, (int_0^1 f_I u_I dxi of every solved species)) of the inlet column whose nodal
    u and species unknowns are ``u_at(xi)``, ``s_at[k](xi)`` (``s_at`` None or empty: no species):
    Lagrange interpolants of ``disc.degree`` per cell on the cells ``edges`` in xi, the constraint's
    rules in xi (the species parts the species rule, as forms.flux_constraint). Complex-safe: a
    complex step of the nodal data differentiates it exactly (InletColumn.flux_derivative)."""
    gy, wy = disc.column_xi_rule()
    fy, fw = disc.species_xi_rule()
    ref = np.linspace(0.0, 1.0, disc.degree + 1)  # equispaced Lagrange nodes per cell

    def lagrange(pts):  # (nodes, points)
        return np.array([np.prod([(pts - ref[m]) / (ref[k] - ref[m]) for m in range(len(ref)) if m != k], axis=0)
                         for k in range(len(ref))])

    basis, fbasis = lagrange(gy), lagrange(fy)
    s_at = tuple(s_at or ())
    qv, qf = 0.0, [0.0] * len(s_at)
    for a, b in zip(edges[:-1], edges[1:]):
        xn = a + (b - a) * ref
        u_n = u_at(xn)
        qv += np.dot((b - a) * wy, u_n @ basis)
        for k, sk in enumerate(s_at):
            qf[k] += np.dot((b - a) * fw, disc.fraction_of(sk(xn) @ fbasis) * (u_n @ fbasis))
    return qv, tuple(qf)


def _species_at(inlet: InletState, disc: Discretisation):
    """The nodal species unknowns of the inlet column as functions of xi (() without species)."""
    h0 = inlet.h0
    if inlet.fractions is None or not disc.species:
        return ()
    return tuple((lambda xi, f=f: disc.species_values(f(xi * h0))) for f in inlet.fractions)


class InletColumn:
    """The discrete inlet column of a problem: the inlet profiles as FE functions on the cells ``edges``
    in xi, and the fluxes it carries, Q_vol = phi h0 int u_I dxi and per solved species
    Q_f = phi h0 int f_I u_I dxi, each in the constraint's rule (``column_integrals``). Every column
    carries the flux of this discrete inlet column (a tabulated profile's interpolant differs from the
    profile by ~1e-4 in flux)."""

    def __init__(self, inlet: InletState, phi: float, disc: Discretisation, edges):
        self.inlet, self.phi, self.disc, self.edges = inlet, phi, disc, np.asarray(edges, dtype=float)
        h0 = inlet.h0
        qv, qf = column_integrals(lambda xi: inlet.u(xi * h0), _species_at(inlet, disc), disc, self.edges)
        self.Q_vol, self.Q_f = phi * h0 * qv, tuple(phi * h0 * q for q in qf)

    def flux(self, ratios) -> float:
        """The flux the constraint imposes at the solved species' density ``ratios``: the mass flux
        (paper), the volume flux (conservative: phi int u h; the constraint carries phi either way)."""
        if self.disc.conservative:
            return self.Q_vol
        q = self.Q_vol
        for r, qf in zip(ratios, self.Q_f):
            q = q + (r - 1.0) * qf
        return q

    def flux_derivative(self, tangent: InletTangent | None, ratios, dphi: float = 0.0, dratios=None) -> float:
        """dQ along the inlet data's derivative ``tangent`` (None: the inlet data do not move), phi's
        ``dphi`` and the ratios' ``dratios``: Q = phi h0 (q_v + sum (r_i - 1) q_f,i) (paper; phi h0 q_v
        conservative) differentiated exactly, the integrals q_v, q_f by a complex step of their nodal
        data."""
        h0, phi, disc = self.inlet.h0, self.phi, self.disc
        qv, qf = self.Q_vol / (phi * h0), [q / (phi * h0) for q in self.Q_f]
        dqv, dqf, dh0 = 0.0, [0.0] * len(qf), 0.0
        if tangent is not None:
            step = 1e-30  # complex step: the derivative to round-off, no cancellation
            u_at = lambda xi: self.inlet.u(xi * h0) + 1j * step * tangent.u(xi)
            s_at = ()
            if self.inlet.fractions is not None and disc.species:
                s_at = tuple((lambda xi, f=f, df=df: disc.species_values(f(xi * h0))
                              + 1j * step * disc.species_derivative(f(xi * h0)) * df(xi))
                             for f, df in zip(self.inlet.fractions, tangent.fractions))
            cv, cf = column_integrals(u_at, s_at, disc, self.edges)
            dqv, dqf, dh0 = np.imag(cv) / step, [np.imag(c) / step for c in cf], tangent.h0
        if disc.conservative:
            return dphi * h0 * qv + phi * dh0 * qv + phi * h0 * dqv
        dratios = dratios or [0.0] * len(qf)
        q, dq = qv, dqv
        for r, dr, qk, dqk in zip(ratios, dratios, qf, dqf):
            q, dq = q + (r - 1.0) * qk, dq + (r - 1.0) * dqk + dr * qk
        return dphi * h0 * q + phi * dh0 * q + phi * h0 * dq


def flux_error(inlet: InletState, phi: float, ratios, disc: Discretisation, edges) -> float:
    """Relative mass-flux error of the discrete inlet column (its parts in the constraint's rules)
    against the profiles' own integral."""
    col = InletColumn(inlet, phi, disc, edges)
    y, w = inlet.column_quadrature()
    u = inlet.u(y)
    f = [fk(y) for fk in inlet.fractions] if inlet.fractions is not None else []
    exact = phi * np.dot(w, mixture_density(f, ratios) * u)
    q = col.Q_vol
    for r, qf in zip(ratios, col.Q_f):  # the mass flux, whichever flux the transport imposes
        q = q + (r - 1.0) * qf
    return float(q / exact - 1.0)


def _graded(density, xi):
    """Limit the fall of a node density to a factor GRADATION per cell, in both directions."""
    n = density.copy()
    step = np.diff(xi)
    k = np.log(GRADATION)
    for i in range(1, n.size):
        n[i] = max(n[i], n[i - 1] * np.exp(-k * n[i - 1] * step[i - 1]))
    for i in range(n.size - 2, -1, -1):
        n[i] = max(n[i], n[i + 1] * np.exp(-k * n[i + 1] * step[i]))
    return n


def _nodes_of(density, xi, ncell: int) -> np.ndarray:
    """The ncell + 1 nodes that put equal integrals of ``density`` into every cell."""
    c = np.concatenate([[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(xi))])
    nodes = np.interp(np.linspace(0.0, c[-1], ncell + 1), c, xi)
    nodes[0], nodes[-1] = 0.0, 1.0
    return nodes


def adapted_nodes(inlet: InletState, phi: float, ratios, graded, disc: Discretisation):
    """(nodes, w, error): the graded nodes blended towards the profile's bends with the smallest
    weight w of BLENDS that carries the mass flux to INLET_FLUX_TARGET (else the best one);
    ``graded`` (the surface-graded nodes) itself when it already does (w = 0)."""
    graded = np.asarray(graded, dtype=float)
    ncell = graded.size - 1
    xi = np.linspace(0.0, 1.0, FINE + 1)
    y = xi * inlet.h0
    u = inlet.u(y)
    f = [fk(y) for fk in inlet.fractions] if inlet.fractions is not None else []
    q = mixture_density(f, ratios) * u
    bend = np.abs(np.gradient(np.gradient(q, xi), xi)) ** (1.0 / 3.0)
    # the graded cells as a density: 1/(cell height) in each cell
    n_graded = 1.0 / np.diff(graded)[np.clip(np.searchsorted(graded, xi, side="right") - 1, 0, ncell - 1)]
    n_graded *= ncell / np.trapezoid(n_graded, xi)
    best = (np.inf, None, None)
    for w in BLENDS:
        if w == 0.0:
            nodes = graded
        elif bend.max() == 0.0:
            break
        else:
            n_bend = ncell * bend / np.trapezoid(bend, xi)
            nodes = _nodes_of(_graded(np.maximum((1.0 - w) * n_graded, w * n_bend), xi), xi, ncell)
        err = flux_error(inlet, phi, ratios, disc, nodes)
        if abs(err) < abs(best[0]):
            best = (err, nodes, w)
        if abs(err) <= INLET_FLUX_TARGET:
            break
    err, nodes, w = best
    err_graded = flux_error(inlet, phi, ratios, disc, graded)
    if abs(err) > abs(err_graded) / MIN_GAIN:
        return graded, 0.0, err_graded  # a smooth profile's O(nxi^-2) error: redistributing does not help
    return nodes, w, err


def adapted_xi_nodes(model: ChuteModel, disc: Discretisation, graded, resolve: bool = True) -> np.ndarray | None:
    """The node vector in xi of a problem's finest mesh adapted to its inlet profiles, or None when
    the ``graded`` nodes (the surface-graded ones numerics asks for) already carry the profiles'
    flux, when ``resolve`` (numerics.resolve_inlet) is off, or in a segregation scene (a prescribed
    flow: no flux constraint)."""
    if not resolve or model.scene == "segregation":
        return None
    nodes, w, _ = adapted_nodes(model.inlet, model.laws.phi, model.laws.ratios, graded, disc)
    return None if w == 0.0 else nodes
