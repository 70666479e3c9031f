r"""Weak forms of the mapped chute model, one function per term.

Coordinates (x, xi), xi = y/h(x): d/dy = (1/h) d/dxi, d/dx|_y = d/dx - xi (h'/h) d/dxi,
dy = h dxi. Every integral below is over the fixed rectangle and has been
multiplied by h (so dy -> dxi), test functions v, w, q, lam:

  momentum     int phi rho [u (h u_x - xi h' u_xi) - h sin(theta)] v + int tau v_xi
  segregation  int u (h f_x - xi h' f_xi) w + int [S f (1-f) + (D/h) f_xi] w_xi
  overburden   int (m_xi + rho) q_xi,  m = 0 at xi = 1
  flux         int (phi rho u h - Q) lam,  lam constant on each column

Free surface tau = 0 and the zero species fluxes at xi = 0, 1 are natural.
The unknown for f is its logit g (f = 1/(1 + e^-g) in (0, 1) for any g):
bounds are preserved without a cap, and the free-surface power law
f ~ (1 - xi)^A becomes g ~ A ln(1 - xi), which the weighted (by f(1-f))
Galerkin form tolerates in the top cell. The overburden form makes the nodal
m the exact integral of the cell-averaged rho (an H1 projection of the
first-order ODE m' = -rho, free of the odd-even mode of a Galerkin m' form).
The flux constraint uses Gauss-Lobatto (trapezoidal) quadrature in x, so it
holds at every node column exactly, not in an L2 sense.

The species equation has two discretisations across the layer (``numerics.species_scheme``):
the logit Galerkin form above, and the box scheme (box.py: vertex-centred finite volumes
in xi on the same nodes, the default at degree 1; with the conservative transport it has
its own face velocities, box.continuity). Both share every other form; with the box scheme the
column integrals of f (and the heavy part of the flux constraint; with the conservative
transport all of the constraint) take its nodal rule in xi (``species_xi_rule``).

A mixture of N species has one species unknown per species but the lightest (Fields.f a
tuple of N - 1 fractions, the lightest's the remainder): rho = 1 + sum (r_i - 1) f_i, the
flux constraint and the column integrals sum over them, and the species equations are the
box scheme's (the logit-Galerkin form above is the binary's, N = 2 only).

Optional SUPG (``numerics.supg``) adds tau_s (b . grad test) R to the u and f
equations, b = (h u, -xi h' u) the mapped transport velocity, R the strong
residual, tau_s = [(2|b_x|/dx)^2 + (2|b_xi|/dxi)^2 + 9 (4 kappa/dxi^2)^2]^(-1/2)
with kappa = D/h (species) or eta/(phi rho h) (momentum).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import ufl

from ..model import quadrature as rules
from ..model.mixture import species_fields
from ..model.physics import Laws, expit
from . import box
from .discretisation import Discretisation
from .mesh import TAGS
from .quadrature import measure


@dataclass
class Fields:
    """UFL views of the unknowns (or prescribed fields) of one scene: ``f`` the solved species'
    fractions (a tuple; None in a flow scene), ``g`` their logits when those are the unknowns."""

    u: object
    h: object
    rho: object
    P: object
    gd: object
    xi: object
    g: tuple | None = None  # logit f
    f: tuple | None = None
    m: object = None  # overburden int_xi^1 rho dxi'
    rho_stress: object = None  # density used in the stresses (rho_T when frozen)
    mesh: object = None
    om: object = None  # mapped vertical velocity as an unknown (conservative transport)
    conservative: bool = False
    om_faces: object = None  # W on the box scheme's control-volume faces (conservative box: box.continuity)

    @property
    def W(self):
        """Mapped vertical velocity W = v - xi h' u (h times d xi/dt): the paper's model has v = 0."""
        return self.om if self.om is not None else -self.xi * self.hp * self.u

    @property
    def hp(self):
        return self.h.dx(0) if not isinstance(self.h, (int, float)) else 0.0


def split(w, disc: Discretisation, laws: Laws, kin=None) -> Fields:
    """Components of the blocked unknown w, named by ``disc.components`` (species unknown f:
    Fields.g is None; the box scheme with the conservative transport: the face velocities omf of
    box.continuity as Fields.om_faces). ``kin``: a segregation scene's prescribed flow."""
    names = disc.components
    fl = _split(w, disc.scene, laws, kin, disc.transport, names, disc.species)
    if "omf" in names:  # (a segregation scene's prescribed flow is x-independent: W = 0, None)
        return dataclasses.replace(fl, om_faces=w[names.index("omf")])
    return fl


def _split(w, scene: str, laws: Laws, kin, transport: str, names, species) -> Fields:
    mesh = w.ufl_function_space().mesh
    xi = ufl.SpatialCoordinate(mesh)[1]
    c = {n: (w[i] if w.ufl_shape else w) for i, n in enumerate(names)}
    cons = transport == "conservative"
    if scene == "flow":
        u, h = c["u"], c["h"]
        m = 1.0 - xi
        P = laws.pressure(h * m)
        return Fields(u=u, h=h, rho=1.0, P=P, gd=u.dx(1) / h, xi=xi, m=m, rho_stress=1.0, mesh=mesh,
                      om=c.get("om"), conservative=cons)
    g = tuple(c[n] for n in species) if species[0].startswith("g") else None
    f = tuple(expit(gk, ufl) for gk in g) if g is not None else tuple(c[n] for n in species)
    if scene == "coupled":
        u, m, h = c["u"], c["m"], c["h"]
        rho = laws.rho(f)
        return Fields(u=u, h=h, rho=rho, P=laws.pressure(h * m), gd=u.dx(1) / h, xi=xi, g=g, f=f, m=m,
                      rho_stress=rho, mesh=mesh, om=c.get("om"), conservative=cons)
    # segregation: only the species; the flow is prescribed on the fixed height kin.h (x-independent: W = 0)
    y = kin.h * xi
    return Fields(u=kin.u(y, ufl), h=kin.h, rho=laws.rho(f), P=kin.P(y, ufl), gd=kin.gd(y, ufl), xi=xi,
                  g=g, f=f, rho_stress=kin.rho_T, mesh=mesh, om=0.0 * xi if cons else None, conservative=cons)


def _transport_velocity(fl: Fields):
    return ufl.as_vector([fl.h * fl.u, fl.W])


def _supg_tau(b, kappa, mesh, degree):
    J = ufl.Jacobian(mesh)  # rectangular cells: the diagonal holds dx, dxi
    hx, hxi = J[0, 0] / degree, J[1, 1] / degree
    return 1.0 / ufl.sqrt((2 * abs(b[0]) / hx) ** 2 + (2 * abs(b[1]) / hxi) ** 2 + 9.0 * (4.0 * kappa / hxi**2) ** 2)


def momentum(fl: Fields, v, laws: Laws, dx, supg: bool = False, degree: int = 1):
    tau = laws.shear_stress(fl.gd, fl.P, fl.rho_stress, ufl)
    adv = fl.h * fl.u * fl.u.dx(0) + fl.W * fl.u.dx(1)
    body = laws.phi * fl.rho * (adv - fl.h * laws.sin)
    F = (body * v + tau * v.dx(1)) * dx
    if supg:
        b = _transport_velocity(fl)
        kappa = laws.viscosity(fl.gd, fl.P, fl.rho_stress, ufl) / (laws.phi * fl.rho * fl.h)
        F += _supg_tau(b, kappa, fl.mesh, degree) * ufl.dot(b, ufl.grad(v)) * (body - tau.dx(1)) * dx
    return F


def species_flux(fl: Fields, laws: Laws):
    """Minus the heavy-species flux in xi of a binary: S f (1-f) + (D/h) f_xi (times h/h), S of the
    density difference r - 1 (the logit-Galerkin scheme's: one solved species)."""
    (f,), (r,) = fl.f, laws.ratios
    S = laws.segregation_coefficient(fl.gd, fl.P, fl.rho_stress, r - 1.0, ufl)
    D = laws.diffusivity(fl.gd, ufl)
    return S * f * (1 - f) + (D / fl.h) * f.dx(1), D


def segregation(fl: Fields, w, laws: Laws, ms: Measures, supg: bool = False, degree: int = 1):
    """The species equation of a binary (the logit-Galerkin scheme): the paper's non-conservative form,
    or (``fl.conservative``) the conservative one, which needs the column rule ``ms.dxq`` and the outlet
    measure ``ms.ds_out``."""
    flux, D = species_flux(fl, laws)
    (f,) = fl.f
    adv = fl.h * fl.u * f.dx(0) + fl.W * f.dx(1)
    dx = ms.dx
    if fl.conservative:
        F = conservative_transport(fl, f, w, ms.dxq, ms.ds_out) + (flux - fl.W * f) * w.dx(1) * dx
    else:
        F = (adv * w + flux * w.dx(1)) * dx
    if supg:
        b = _transport_velocity(fl)
        F += _supg_tau(b, D / fl.h, fl.mesh, degree) * ufl.dot(b, ufl.grad(w)) * (adv - flux.dx(1)) * dx
    return F


def conservative_transport(fl: Fields, f, w, dxq, ds_out):
    r"""int d(h u f)/dx w of the fraction f, integrated by parts in x with the column rule (Gauss-Lobatto in x):

        - int h u f w_x dxq + int_{x = L} h u f w dxi     (w = 0 at the inlet, Dirichlet f).

    Tested with a column function w = phi_i(x) (which the Q1/Q2 space contains: the sum of a
    column's test functions), the xi-flux terms vanish (w_xi = 0) and this term becomes a
    difference of the column heavy fluxes q_H(x_k) = int h u f dxi at the Gauss-Lobatto nodes:
    (q_{i+1} - q_{i-1})/2 = 0 inside, (q_N - q_{N-1})/2 = 0 at the outlet, hence q_H(x_k) = q_H(0)
    at EVERY node column, exactly (to solver tolerance), in the constraint's own quadrature."""
    huf = fl.h * fl.u * f  # the species' flux
    return -huf * w.dx(0) * dxq + huf * w * ds_out


def continuity(fl: Fields, q, dx):
    """The mapped vertical velocity from continuity d(h u)/dx + dW/dxi = 0, W = 0 at the base
    (Dirichlet): the same H1 projection of a first-order ODE in xi as the overburden. (The
    Gauss-Lobatto column rule here, a central difference of h u at each node column, gave the
    same MMS orders but lost Newton convergence on long chutes with dx >> h: an undamped
    odd-even mode in x.)"""
    return (fl.om.dx(1) + (fl.h * fl.u).dx(0)) * q.dx(1) * dx


def overburden(fl: Fields, q, dx):
    return (fl.m.dx(1) + fl.rho) * q.dx(1) * dx


def flux_constraint(fl: Fields, lam, laws: Laws, Q, dxq, dxq_f=None):
    """Mass flux Q at every column; conservative transport imposes the volume flux Q instead
    (then mass and every species' flux are conserved as well). ``dxq_f``: the column rule of the
    species parts (r_i - 1) f_i u h (the box scheme's own, nodal in xi; default ``dxq``)."""
    if fl.conservative or fl.f is None:
        rho = 1.0 if fl.conservative else fl.rho
        return (laws.phi * rho * fl.u * fl.h - Q) * lam * dxq
    F = (laws.phi * fl.u * fl.h - Q) * lam * dxq
    for f, r in zip(fl.f, laws.ratios):
        F += laws.phi * (r - 1.0) * f * fl.u * fl.h * lam * (dxq_f or dxq)
    return F


def volume_measure(mesh, disc: Discretisation):
    """dx for the volume terms, at ``disc.volume_degree``."""
    return ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": disc.volume_degree})


def column_measures(mesh, disc: Discretisation):
    """(dxq, dxq_f): the column rule, and the one of the column integrals of f
    (``disc.species_xi_rule``; the same measure object unless the scheme is box)."""
    nodes = rules.lagrange_nodes(disc.degree)
    dxq = measure(mesh, nodes, disc.column_xi_rule())
    if not disc.box or disc.conservative:  # conservative box: both nodal
        return dxq, dxq
    return dxq, measure(mesh, nodes, disc.species_xi_rule())


def surface_measure(mesh, facet_tags, surface_tag: int):
    """ds on the free surface (the box scheme's outflow term; Gauss in x, exact for its cubics)."""
    return ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags, subdomain_id=surface_tag,
                       metadata={"quadrature_degree": 2 * box.NX_GAUSS - 1})


def outlet_measure(mesh, facet_tags, outlet_tag: int, disc: Discretisation):
    """ds on the outlet with the column rule's Gauss points in xi (so the outlet term of the
    conservative transport sees the same column integral as the constraint)."""
    return ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags, subdomain_id=outlet_tag,
                       metadata={"quadrature_degree": 2 * disc.column_points - 1})


@dataclass(frozen=True)
class Measures:
    """The measures of a problem's forms: volume terms, the column rule, the column rule of the
    integrals of f (``species_xi_rule``), the outlet and the free surface."""

    dx: object
    dxq: object = None
    dxq_f: object = None
    ds_out: object = None
    ds_top: object = None


def problem_measures(mesh, facet_tags, disc: Discretisation) -> Measures:
    dxq, dxq_f = column_measures(mesh, disc)
    return Measures(volume_measure(mesh, disc), dxq, dxq_f, outlet_measure(mesh, facet_tags, TAGS["outlet"], disc),
                    surface_measure(mesh, facet_tags, TAGS["surface"]))


def residual(w, laws: Laws, Q, disc: Discretisation, facet_tags, kin=None, groups=None):
    """The residual of a scene: only the pieces that scene (and transport) needs.

    ``disc.scheme`` = "box" (paper transport, degree 1) takes the species equations from box.py;
    SUPG then applies to u only. ``kin``: the prescribed flow of a segregation scene; ``groups``:
    the species by density (mixture.Mixture.groups; default: a binary's)."""
    V = w.function_space
    ms = problem_measures(V.mesh, facet_tags, disc)
    scene = disc.scene
    t = ufl.TestFunction(V)
    names = disc.components
    test = {n: (t[i] if t.ufl_shape else t) for i, n in enumerate(names)}
    fl = split(w, disc, laws, kin)
    tests = tuple(test[n] for n in disc.species)
    species = None
    if tests and disc.box:
        if scene == "segregation":  # the frozen flow's overburden, for the Peclet integral
            fl = dataclasses.replace(fl, m=fl.P / (laws.K * laws.phi * fl.h))
        groups = groups if groups is not None else tuple((i,) for i in range(len(tests) + 1))
        if fl.conservative:
            species = box.conservative_species(fl, tests, laws, V.mesh)
        else:
            species = box.species(fl, tests, laws, V.mesh, ms.ds_top, disc.species_x, groups)
    elif tests:
        species = segregation(fl, tests[0], laws, ms, disc.supg, disc.degree)
    if scene == "segregation":
        return species
    F = momentum(fl, test["u"], laws, ms.dx, disc.supg, disc.degree)
    if scene == "coupled":
        F += species + overburden(fl, test["m"], ms.dx)
    if "om" in test:
        F += continuity(fl, test["om"], ms.dx)
    if "omf" in test:
        F += box.continuity(fl, test["omf"], V.mesh)
    return F + flux_constraint(fl, test["h"], laws, Q, ms.dxq, ms.dxq_f)


def column_forms(fl: Fields, laws: Laws, lam, dxq, dxq_f) -> dict:
    """Column integrals (int_0^1 . dxi, tested by column functions lam) that feed
    solution.Profiles, each in the rule the equations use: f-parts in ``dxq_f``. Per solved species
    (named like its unknown: q_H, q_H2, ..., f_mean, f_mean2, ..., xif_mean, ...) its mass flux
    phi r_i int f_i u h and the moments int f_i, int xi f_i."""
    out = {"U": fl.u * lam * dxq, "weight": lam * dxq}
    if fl.f is None:
        out["q"] = laws.phi * fl.rho * fl.u * fl.h * lam * dxq
        return out
    q = laws.phi * fl.u * fl.h * lam * dxq
    n = len(fl.f)
    for f, r, kq, kf, kx in zip(fl.f, laws.ratios, species_fields(n, "q_H"), species_fields(n, "f_mean"),
                                species_fields(n, "xif_mean")):
        heavy = laws.phi * f * fl.u * fl.h * lam  # the factors in the integrand: r may be a field
        q = q + (r - 1.0) * heavy * dxq_f
        out.update({kq: r * heavy * dxq_f, kf: f * lam * dxq_f, kx: fl.xi * f * lam * dxq_f})
    out["q"] = q
    return out


def ratio_index(name: str) -> int | None:
    """The solved species of a law name of a density ratio (r: 0, r2: 1, ...), None for another name."""
    if name == "r":
        return 0
    return int(name[1:]) - 1 if name[:1] == "r" and name[1:].isdigit() and int(name[1:]) >= 2 else None


def with_parameters(laws: Laws, **values) -> Laws:
    """A copy of the laws whose named parameters are dolfinx Constants (continuation) or DG0
    Functions (differentiation, fem/parameters.py): Laws fields, mu_s, mu_m, I0 of its rheology, or
    single density ratios by their law names (r, r2, ...: ``ratio_index``)."""
    rheology = {k: values.pop(k) for k in ("mu_s", "mu_m", "I0") if k in values}
    if rheology:
        values["rheology"] = dataclasses.replace(laws.rheology, **rheology)
    single = {ratio_index(k): values.pop(k) for k in list(values) if ratio_index(k) is not None}
    if single:
        ratios = list(values.get("ratios", laws.ratios))
        for k, v in single.items():
            ratios[k] = v
        values["ratios"] = tuple(ratios)
    return dataclasses.replace(laws, **values)
