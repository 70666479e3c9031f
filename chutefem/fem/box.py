r"""The species equation as vertex-centred finite volumes in xi (the box method).

Why: under a receding free surface (h' < 0) the paper's model carries heavy grains
up to xi = 1, where S ~ 1/P is infinite; the continuum then has a packed heavy layer
thinner than any cell on top of a depleted one. The logit-Galerkin form cannot hold
both in its top cell: its surface node takes the depleted value and the heavy
content of the fastest layer is too low, which through the mass-flux constraint is
an h error that converges at order ~0.8 in nxi (docs/accuracy-and-cost.md). The
marching solver's finite volumes, whose top cell can pack, converge faster. This is
the same discrete operator on the FEM's nodes, so the top control volume can pack too.

Node j of a column owns the control volume between the xi-midpoints of its two
cells (half cells at the base and at the surface). Per cell (node b below, t above),
evaluated at its xi-midpoint with Gauss points in x:

  mesh motion  G = c f_donor,  c = -xi h'   (geometric-conservation form: moving
               the grid alone keeps int f dy, f = 0 and f = 1 stay uniform)
  segregation  Phi = k [B(Pe) f_b (1 - f_t) - B(-Pe) f_t (1 - f_b)]   (upward heavy
               flux, exponentially fitted for an exclusion drift, model/closures.py),
               k = D/(h a),  Pe = B_r/(mu K phi) int_b^{b+a} dxi/m  (S h/D = B_r/(mu K phi m),
               integrated exactly for m linear in the cell)
  surface      G_s = -h' f_N^p: heavy grains leave a receding surface only from a packed
               top (model/closures.surface_trace), Phi_s = 0; base: no flux

with a = dxi, except in the top cell, whose upper node stands for its control volume
[1 - dxi/2, 1] at the volume's centre 1 - dxi/4 (at xi = 1 itself P = 0 and Pe is
infinite). The transport u (h f)_x is lumped in xi (node values: the control-volume
content). Along x (``numerics.species_x``) the default is backward Euler, x being the
time-like direction of this parabolic problem: node column i's equation is every term above
at x_i, in its upstream cell, with (h f)_x and h' the one-sided differences over that cell
(the same difference in both: the grid motion keeps f = 1 uniform). That is causal and
monotone with f itself as the nodal unknown (``numerics.species_unknown``), and first order
in x. The alternative, Galerkin in x (central, second order), does not damp the packed-surface
front near the inlet: above r ~ 4.8 the front pins to the mesh as node-to-node wiggles in x
and the discrete branch folds (measured, issue 14: no globalisation passes it), and with the
logit g = logit f as the unknown, a depleted surface drives g to -inf (Jacobian eigenvalues
~1e-28). Measured on 250 x 50 graded 10/10: euler + f converges at r = 5, 7, 10 in 11-13
Newton iterations; galerkin + logit fails at r = 5; galerkin + f converges but leaves
f = -0.045 behind the near-plug inlet; euler + logit fails at r = 10. The first-order x
error on the default case (nx 250, nxi 50) is 2.0e-3 d in h_outlet (8e-5 relative) and 4.6e-3 d
in Delta y_com (Richardson, nx 63 .. 1000 at order 1.0), below the error in xi at nxi 25-50
(docs/numerics.md). Every other form (momentum, overburden, flux constraint)
and the column rule are the Galerkin ones: a trapezoidal (nodal) rule in xi for the
column integrals and the overburden's rho was measured too - the same errors in the
developing flow, but an 8x larger far-field h defect (2.3e-3 d against 3.1e-4 at
31 deg, nxi 100). The conservative transport keeps its own Galerkin form (forms.py).
"""

from __future__ import annotations

import ufl

from ..model import quadrature as rules
from ..model.closures import exclusion_flux, peclet, surface_trace
from ..model.physics import Laws, expit
from .quadrature import measure

NX_GAUSS = 3  # Gauss points in x of the box rules (the transport terms are cubic there)


def measures(mesh, x_scheme: str = "galerkin"):
    """(dx_node: the nodes in xi, control-volume integrals; dx_edge: the cell midpoint in xi, the
    fluxes between a cell's two nodes), in x Gauss (galerkin) or the cell's downstream end (euler)."""
    gx = rules.DOWNSTREAM if x_scheme == "euler" else rules.gauss(NX_GAUSS)
    return measure(mesh, gx, rules.LOBATTO2), measure(mesh, gx, rules.MIDPOINT)


def upstream(v, mesh):
    """At the downstream end of a cell in x, the value of the Q1 function ``v`` at its upstream
    end (v is linear in x along a cell)."""
    return v - ufl.Jacobian(mesh)[0, 0] * v.dx(0)


def species(fl, w, laws: Laws, mesh, ds_top, x_scheme: str = "galerkin"):
    """The paper's species equation, tested with w (``fl``: forms.Fields with the species unknown,
    g = logit f or f itself (g None), and m the overburden, or the frozen flow's P/(K phi h) in a segregation scene).

    ``x_scheme``: galerkin (Gauss in x) or euler: backward Euler in x, every term of node
    column i evaluated at x_i in its upstream cell [x_{i-1}, x_i] (quadrature at the cell's
    downstream end), the transport the difference ((h f)_i - (h f)_{i-1}) / dx and h' the same
    one-sided difference, so the mesh motion keeps f = 1 uniform (the discrete GCL)."""
    dx_node, dx_edge = measures(mesh, x_scheme)
    dxi = ufl.Jacobian(mesh)[1, 1]  # columns are aligned: the cell height in xi
    # the two nodes of the cell (the unknown, g = logit f or f itself, is linear in xi)
    v = fl.g if fl.g is not None else fl.f
    to_f = (lambda s: expit(s, ufl)) if fl.g is not None else (lambda s: s)
    half = 0.5 * dxi * v.dx(1)
    f_b, f_t = to_f(v - half), to_f(v + half)
    top = ufl.gt(fl.xi + 0.5 * dxi, 1.0 - 1e-9)
    a = ufl.conditional(top, 0.75 * dxi, dxi)
    # transport (lumped in xi) and mesh motion (donor cell; surface: packed-top closure)
    c = -fl.xi * fl.hp
    G = c * ufl.conditional(ufl.gt(c, 0.0), f_b, f_t)
    uw = fl.u * w
    receding = ds_top is not None and not isinstance(fl.hp, float)
    if x_scheme == "euler":
        h_up = fl.h if isinstance(fl.h, (int, float)) else upstream(fl.h, mesh)  # a frozen flow's h: fixed
        hf_up = h_up * to_f(upstream(v, mesh))
        F = fl.u * (fl.h * fl.f - hf_up) / ufl.Jacobian(mesh)[0, 0] * w * dx_node - G * uw.dx(1) * dx_edge
        if receding:  # at the surface node of column i (the node rule's weight there is dxi / 2)
            at_top = ufl.gt(fl.xi, 1.0 - 1e-9)
            F += ufl.conditional(at_top, -2.0 / dxi * fl.hp * surface_trace(fl.f) * uw, 0.0) * dx_node
    else:
        F = fl.u * (fl.h * fl.f).dx(0) * w * dx_node - G * uw.dx(1) * dx_edge
        if receding:
            F += -fl.hp * surface_trace(fl.f) * uw * ds_top
    # segregation-diffusion: int dxi/m from node b to b + a, m linear in the cell
    m_xi = fl.m.dx(1)
    m_b = fl.m - 0.5 * dxi * m_xi
    log_integral = (ufl.ln(m_b + m_xi * a) - ufl.ln(m_b)) / m_xi
    rho_mu = 0.5 * (laws.rho(f_b) + laws.rho(f_t)) if fl.rho_stress is fl.rho else fl.rho_stress
    mu = laws.friction(fl.gd, fl.P, rho_mu, ufl)
    Pe = peclet(laws, mu, log_integral)
    k = laws.diffusivity(fl.gd, ufl) / (fl.h * a)
    Phi = exclusion_flux(f_b, f_t, k, Pe, ufl)
    return F - Phi * w.dx(1) * dx_edge
