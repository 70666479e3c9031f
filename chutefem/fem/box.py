r"""The species equation as vertex-centred finite volumes in xi (the box method).

Why: under a receding free surface (h' < 0) the paper's model carries heavy grains
up to xi = 1, where S ~ 1/P is infinite; the continuum then has a packed heavy layer
thinner than any cell on top of a depleted one. The logit-Galerkin form cannot hold
both in its top cell: its surface node takes the depleted value and the heavy
content of the fastest layer is too low, which through the mass-flux constraint is
an h error that converges below order 1 in nxi (docs/accuracy-and-cost.md). The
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
in x. Why: the alternative, Galerkin in x (central, second order), does not damp the
packed-surface front near the inlet, which at high density ratios pins to the mesh as
node-to-node wiggles in x until the discrete branch folds, and Galerkin in x with f leaves
f < 0 behind a near-plug inlet; with the logit g = logit f as the unknown, a depleted surface
drives g to -inf (a singular Jacobian). The first-order x error is below the error in xi at
the default meshes (docs/numerics.md; the stiff cases that decided it: docs/design-notes.md).
Every other form (momentum, overburden, flux constraint) and the column rule are the Galerkin
ones (a nodal rule in xi for the column integrals and the overburden's rho has a larger
far-field h defect). The conservative transport has its own control-volume form (below).

A mixture of N species has these equations for each species but the lightest (whose
fraction is the remainder): its segregation flux the sum over the other species of the same
exclusion flux for the pair's density difference (``segregation_fluxes``,
closures.species_fluxes), its surface trace the nested closure of closures.surface_traces,
and every other term its own (``transport``); for a binary they are the terms above.
"""

from __future__ import annotations

import ufl

from ..model import quadrature as rules
from ..model.closures import peclet, species_fluxes, surface_traces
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
    end (v is linear in x along a cell; a number, e.g. a frozen flow's h, is its own value)."""
    return v if isinstance(v, (int, float)) else v - ufl.Jacobian(mesh)[0, 0] * v.dx(0)


def species(fl, tests, laws: Laws, mesh, ds_top, x_scheme: str = "galerkin", groups=((0,), (1,))):
    """The paper's species equations of every solved species, species k tested with ``tests[k]``
    (``fl``: forms.Fields with the species unknowns, g = logit f or f itself (g None), and m the
    overburden, or the frozen flow's P/(K phi h) in a segregation scene; ``groups``: the species by
    density, for the surface traces, model/closures.surface_traces).

    The segregation-diffusion fluxes of all species are one sum of pairwise fluxes
    (``segregation_fluxes``); every other term is the species' own (``transport``), the same
    operator for each."""
    dx_node, dx_edge = measures(mesh, x_scheme)
    cells = _cell_nodes(fl, mesh)
    fluxes = segregation_fluxes(fl, laws, cells)
    traces = surface_traces(fl.f, groups)
    F = None
    for k, w in enumerate(tests):
        Fk = transport(fl, k, w, mesh, ds_top, x_scheme, cells, traces[k]) - fluxes[k] * w.dx(1) * dx_edge
        F = Fk if F is None else F + Fk
    return F


def transport(fl, k, w, mesh, ds_top, x_scheme: str, cells, trace):
    """Species k's transport along x and mesh motion, tested with w: ``x_scheme`` galerkin (Gauss in x)
    or euler: backward Euler in x, every term of node column i evaluated at x_i in its upstream cell
    [x_{i-1}, x_i] (quadrature at the cell's downstream end), the transport the difference
    ((h f)_i - (h f)_{i-1}) / dx and h' the same one-sided difference, so the mesh motion keeps f = 1
    uniform (the discrete GCL). ``cells``: _cell_nodes; ``trace``: the species' surface trace."""
    dx_node, dx_edge = measures(mesh, x_scheme)
    dxi, f_b, f_t, a = cells
    v, f = (fl.g if fl.g is not None else fl.f)[k], fl.f[k]
    to_f = _to_f(fl)
    # transport (lumped in xi) and mesh motion (donor cell; surface: packed-top closure)
    c = -fl.xi * fl.hp
    G = c * ufl.conditional(ufl.gt(c, 0.0), f_b[k], f_t[k])
    uw = fl.u * w
    receding = ds_top is not None and not isinstance(fl.hp, float)
    if x_scheme == "euler":
        hf_up = upstream(fl.h, mesh) * to_f(upstream(v, mesh))
        F = fl.u * (fl.h * f - hf_up) / ufl.Jacobian(mesh)[0, 0] * w * dx_node - G * uw.dx(1) * dx_edge
        if receding:  # at the surface node of column i (the node rule's weight there is dxi / 2)
            at_top = ufl.gt(fl.xi, 1.0 - 1e-9)
            F += ufl.conditional(at_top, -2.0 / dxi * fl.hp * trace * uw, 0.0) * dx_node
    else:
        F = fl.u * (fl.h * f).dx(0) * w * dx_node - G * uw.dx(1) * dx_edge
        if receding:
            F += -fl.hp * trace * uw * ds_top
    return F


def _cell_nodes(fl, mesh):
    """(dxi, f_b, f_t, a) of a cell at its xi-midpoint: the cell height, the solved species' fractions
    at its two nodes (tuples; each unknown, g = logit f or f itself, is linear in xi), and the length a
    of the segregation flux's integral (3/4 of the top cell: its upper node stands for [1 - dxi/2, 1]
    at 1 - dxi/4)."""
    dxi = ufl.Jacobian(mesh)[1, 1]  # columns are aligned: the cell height in xi
    to_f = _to_f(fl)
    ends = [xi_ends(v, mesh) for v in (fl.g if fl.g is not None else fl.f)]
    top = ufl.gt(fl.xi + 0.5 * dxi, 1.0 - 1e-9)
    return (dxi, tuple(to_f(e[0]) for e in ends), tuple(to_f(e[1]) for e in ends),
            ufl.conditional(top, 0.75 * dxi, dxi))


def xi_ends(v, mesh):
    """At a cell's xi-midpoint, the values of the Q1 function ``v`` at the cell's lower and upper
    nodes (v is linear in xi along a cell; the counterpart in x of upstream and downstream)."""
    half = 0.5 * ufl.Jacobian(mesh)[1, 1] * v.dx(1)
    return v - half, v + half


def _to_f(fl):
    return (lambda s: expit(s, ufl)) if fl.g is not None else (lambda s: s)


def segregation_fluxes(fl, laws: Laws, cells):
    """The upward flux of every solved species through a cell's midpoint by segregation and diffusion:
    the sum of the exponentially fitted pairwise exclusion fluxes (model/closures.species_fluxes), with
    Pe_ij from int dxi/m from node b to b + a (m linear in the cell, integrated exactly)."""
    _, f_b, f_t, a = cells
    m_xi = fl.m.dx(1)
    m_b = xi_ends(fl.m, fl.mesh)[0]
    log_integral = (ufl.ln(m_b + m_xi * a) - ufl.ln(m_b)) / m_xi
    rho_mu = 0.5 * (laws.rho(f_b) + laws.rho(f_t)) if fl.rho_stress is fl.rho else fl.rho_stress
    mu = laws.friction(fl.gd, fl.P, rho_mu, ufl)
    k = laws.diffusivity(fl.gd, ufl) / (fl.h * a)
    ratios = (1.0, *laws.ratios)
    return species_fluxes(f_b, f_t, k, lambda i, j: peclet(laws, mu, log_integral, ratios[i] - ratios[j]), ufl)


# -- the conservative transport (model.transport = conservative) ------------------------------
#
# (h u f)_x + (W f)_xi = (segregation-diffusion)_xi with W from continuity (h u)_x + W_xi = 0,
# W(0) = 0. The same control volumes, backward Euler in x: node j of column i balances
#
#   CV_j [(h u f)_i - (h u f)_{i-1}] / dx + F_{j+1/2} - F_{j-1/2} = 0,   F = W f_donor + Phi,
#
# F = 0 at the base and at the free surface (the kinematic condition). W lives on the control
# volumes' faces: the nodal unknown om_j (the component omf) is W at the upper face of CV j (the
# midpoint of cell (j, j+1); om_N at the surface), fixed by the same balance with f = 1,
#
#   CV_j [(h u)_i - (h u)_{i-1}] / dx + om_j - om_{j-1} = 0,   om_{-1} = 0 (the base).
#
# So f = 1 (and f = 0) solve the species equation exactly, the scheme is monotone (donor cell,
# exponentially fitted flux) with f itself the unknown, and the sum over a column telescopes:
# with the volume flux imposed in the same nodal rule, om_N = 0 exactly and the column heavy
# flux sum_j CV_j (h u f)_j is the inlet's at every node column (the paper transport's box
# scheme cannot have this: its model is not conservative). The inlet column, which has no
# upstream cell, takes the continuity balance of the first cell (a forward difference).
# The momentum keeps the Galerkin W (forms.continuity, the field om): a W from these backward
# differences in the Galerkin momentum let an odd-even mode in x grow near the inlet on meshes
# with dx below ~5 d.


def conservative_species(fl, tests, laws: Laws, mesh):
    """The conservative species equations on the control volumes (backward Euler in x), species k
    tested with ``tests[k]``."""
    dx_node, dx_edge = measures(mesh, "euler")
    cells = _cell_nodes(fl, mesh)
    _, f_b, f_t, _ = cells
    fluxes = segregation_fluxes(fl, laws, cells)
    F = None
    for k, w in enumerate(tests):
        v = (fl.g if fl.g is not None else fl.f)[k]
        huf_up = upstream(fl.h, mesh) * upstream(fl.u, mesh) * _to_f(fl)(upstream(v, mesh))
        Fk = (fl.h * fl.u * fl.f[k] - huf_up) / ufl.Jacobian(mesh)[0, 0] * w * dx_node
        flux = fluxes[k]
        if fl.om_faces is not None:  # None: a prescribed x-independent flow, W = 0
            W = face_velocity(fl.om_faces, mesh)
            flux += W * ufl.conditional(ufl.gt(W, 0.0), f_b[k], f_t[k])
        Fk = Fk - flux * w.dx(1) * dx_edge
        F = Fk if F is None else F + Fk
    return F


def face_velocity(om, mesh):
    """At a cell's xi-midpoint, W on the face there: the value of om at the cell's lower node."""
    return xi_ends(om, mesh)[0]


def continuity(fl, q, mesh):
    """The face velocities (``fl.om_faces``) from the control-volume balance of the volume (see above)."""
    J = ufl.Jacobian(mesh)
    dxi = J[1, 1]
    om = fl.om_faces
    X = ufl.SpatialCoordinate(mesh)
    q_bottom, q_top = xi_ends(q, mesh)  # the test function at the cell's two nodes
    at_base = ufl.conditional(ufl.lt(X[1] - 0.5 * dxi, 1e-9), 1.0, 0.0)
    faces = om.dx(1) * q_top + at_base * face_velocity(om, mesh) * q_bottom / dxi
    hu = fl.h * fl.u
    F = (hu - upstream(fl.h, mesh) * upstream(fl.u, mesh)) / J[0, 0] * q * measure(mesh, rules.DOWNSTREAM,
                                                                                     rules.LOBATTO2)
    F += faces * measure(mesh, rules.DOWNSTREAM, rules.MIDPOINT)
    at_inlet = ufl.conditional(ufl.lt(X[0], 1e-9 * J[0, 0]), 1.0, 0.0)
    down = downstream(fl.h, mesh) * downstream(fl.u, mesh)
    F += at_inlet * (down - hu) / J[0, 0] * q * measure(mesh, rules.UPSTREAM, rules.LOBATTO2)
    F += at_inlet * faces * measure(mesh, rules.UPSTREAM, rules.MIDPOINT)
    return F


def downstream(v, mesh):
    """At the upstream end of a cell in x, the value of the Q1 function ``v`` at its downstream end."""
    return v if isinstance(v, (int, float)) else v + ufl.Jacobian(mesh)[0, 0] * v.dx(0)
