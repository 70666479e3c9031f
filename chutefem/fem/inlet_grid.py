"""Cells across the layer that carry the inlet profiles' mass flux (``numerics.resolve_inlet``).

The FEM imposes the inlet profiles as nodal values, and every column carries the flux
of that discrete inlet column (problem.ChuteProblem.flux). A profile that bends within
a cell is then a different inlet: the near-plug table of the stiff matrix (u = 5 above
a 1 d sheared base layer) lies inside the first cell of 50 graded 10 to the surface
(1.27 d), and its discrete column carries 0.57 % less mass flux than the profile.

Grading the cells geometrically towards the base was measured first and rejected: the
flux error is not monotone in the grading (nxi 50, surface grading 10: base grading 10
gives 9e-5, 20 gives 3e-4, 50 gives 2.3e-4, growth 1.2 per cell), because what matters is
where nodes fall relative to the bend of the profile (y = 0.75..1 d here), not the size of
the base cell; and slow growth takes the cells of the surface layer away (surface cell
0.14 d -> 1.2 d). So the cells are placed where the profile bends: node density

    n(xi) = max[(1 - w) n_graded(xi), w N |q''|^(1/3) / int |q''|^(1/3)],

q = (1 + (r - 1) f) u the mass-flux integrand (|q''|^(1/3) equidistributes the flux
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

from ..model.inlet import inlet_state
from . import forms

INLET_FLUX_TARGET = 1e-4
BLENDS = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
GRADATION = 1.3   # the density may fall by at most this factor per cell (neighbouring cells: <= ~1.6)
FINE = 4000       # points of the fine grid in xi on which the density is built
MIN_GAIN = 10.0   # short of the target, a blend is kept only if it cuts the flux error this much


def column_integrals(u_at, s_at, species: str, edges, degree: int, scheme: str, transport: str = "paper") -> tuple:
    """(int_0^1 u_I dxi, int_0^1 f_I u_I dxi) of the inlet column whose nodal u and species unknown
    (``species``: g = logit f, or f) are ``u_at(xi)``, ``s_at(xi)`` (None: monodisperse): Lagrange
    interpolants per cell on the cells ``edges`` in xi, the constraint's rules in xi (the heavy part
    the species rule, as forms.flux_constraint). Complex-safe: a complex step of the nodal data
    differentiates it exactly (problem.ChuteProblem.flux_derivative)."""
    gy, wy = forms.column_xi_rule(degree, scheme, transport)
    fy, fw = forms.species_xi_rule(degree, scheme)
    ref = np.linspace(0.0, 1.0, degree + 1)  # equispaced Lagrange nodes per cell

    def lagrange(pts):  # (nodes, points)
        return np.array([np.prod([(pts - ref[m]) / (ref[k] - ref[m]) for m in range(len(ref)) if m != k], axis=0)
                         for k in range(len(ref))])

    basis, fbasis = lagrange(gy), lagrange(fy)
    qv = qf = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        xn = a + (b - a) * ref
        u_n = u_at(xn)
        qv += np.dot((b - a) * wy, u_n @ basis)
        if s_at is not None:
            qf += np.dot((b - a) * fw, forms.fraction_of(s_at(xn) @ fbasis, species) * (u_n @ fbasis))
    return qv, qf


def column_fluxes(u, f, species: str, h0: float, phi: float, edges, degree: int, scheme: str) -> tuple[float, float]:
    """(Q_vol, Q_f) of the discrete inlet column: Q_vol = phi h0 int u_I, Q_f = phi h0 int f_I u_I,
    the profiles u(y), f(y) (f None: monodisperse) as FE functions on the cells ``edges`` in xi
    (f through the FEM's species unknown ``species``: g = logit f, or f), each part in its column rule."""
    s_at = None if f is None else (lambda xi: forms.species_values(f(xi * h0), species))
    qv, qf = column_integrals(lambda xi: u(xi * h0), s_at, species, edges, degree, scheme)
    return phi * h0 * qv, phi * h0 * qf


def flux_error(inlet, species: str, phi: float, r: float, edges, degree: int, scheme: str) -> float:
    """Relative mass-flux error of the discrete inlet column against the profiles' own integral."""
    qv, qf = column_fluxes(inlet.u, inlet.f, species, inlet.h0, phi, edges, degree, scheme)
    y, w = inlet.column_quadrature()
    u = inlet.u(y)
    f = inlet.f(y) if inlet.f is not None else np.zeros_like(y)
    exact = phi * np.dot(w, (1.0 + (r - 1.0) * f) * u)
    return float((qv + (r - 1.0) * qf) / exact - 1.0)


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


def adapted_nodes(inlet, species: str, phi: float, r: float, graded, degree: int, scheme: str):
    """(nodes, w, error): the graded nodes blended towards the profile's bends with the smallest
    weight w of BLENDS that carries the mass flux to INLET_FLUX_TARGET (else the best one);
    ``graded`` (the surface-graded nodes) itself when it already does (w = 0)."""
    graded = np.asarray(graded, dtype=float)
    ncell = graded.size - 1
    xi = np.linspace(0.0, 1.0, FINE + 1)
    y = xi * inlet.h0
    u = inlet.u(y)
    f = inlet.f(y) if inlet.f is not None else np.zeros_like(y)
    q = (1.0 + (r - 1.0) * f) * u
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
        err = flux_error(inlet, species, phi, r, nodes, degree, scheme)
        if abs(err) < abs(best[0]):
            best = (err, nodes, w)
        if abs(err) <= INLET_FLUX_TARGET:
            break
    err, nodes, w = best
    err_graded = flux_error(inlet, species, phi, r, graded, degree, scheme)
    if abs(err) > abs(err_graded) / MIN_GAIN:
        return graded, 0.0, err_graded  # a smooth profile's O(nxi^-2) error: redistributing does not help
    return nodes, w, err


def adapted_xi_nodes(case, graded) -> np.ndarray | None:
    """The node vector in xi of a case's finest mesh adapted to its inlet profiles, or None when
    the ``graded`` nodes (the surface-graded ones numerics asks for) already carry the profiles'
    mass flux, when ``numerics.resolve_inlet`` is off, or in a segregation scene (a prescribed
    flow: no flux constraint)."""
    n = case.numerics
    if not n.resolve_inlet or case.scene == "segregation":
        return None
    inlet = inlet_state(case)
    r = case.material.density_ratio if inlet.f is not None else 1.0
    species = forms.Discretisation.of_case(case).species_unknown
    nodes, w, _ = adapted_nodes(inlet, species, case.material.solids_fraction, r, graded, n.degree,
                                case.species_scheme)
    return None if w == 0.0 else nodes
