r"""Method of manufactured solutions for the FEM operators (chutefem/fem/forms.py).

Weak MMS: the discrete problem solved is

    F_mms(w; v) = F(w; v) - F(w_e; v) = 0,

where F is the package's own weak form and w_e the manufactured state written
as UFL expressions of the SpatialCoordinate (x, xi). No source term is pasted:
w_e solves the discrete problem up to the discretisation error only, so the
errors of the Galerkin solution w_h measure the convergence of the
discretisation (operators, quadrature, Dirichlet data, the column reduction
T = blockdiag(I, E) of h(x), the exact Jacobian and the reduced Newton).

Scenes covered:
* momentum with h(x) prescribed (u unknown),
* segregation with u, h prescribed (g = logit f unknown),
* continuity with u, h prescribed (W unknown; conservative transport),
* flow with h FREE: forms.residual('flow') on (u, H), h from the flux constraint
  int phi u h lam = int phi u_e h_e lam, h(0) = h_e(0),
* coupled with h FREE: forms.residual('coupled') on (u, g, m, H).

Manufactured fields (L = 20, xi in [0, 1]):
  u_e = a(x) (2 xi - xi^2) + b(x) xi^2 (1 - xi)^2, a = 5 + sin s, b = cos(2 s)/2, s = pi x / L
      du/dxi = 2 (1 - xi) [a + b xi (1 - 2 xi)] > 0 vanishes like (1 - xi): with P ~ (1 - xi)
      the segregation coefficient S ~ |gd| / P stays bounded at the free surface;
  f_e = 1/2 + sin(s + 1/2) cos(pi xi) / 4 in [0.25, 0.75];
  h_e = 10 (1 + 0.15 cos s): a thinning layer (h' <= 0), as in the default case.
      (With h' > 0 the mapped transport velocity (h u, -xi h' u) points INTO the
      domain at xi = 1, where the diffusion degenerates: an inflow boundary with
      only a natural condition. Then the observed orders are far below theory on
      8x4 .. 64x32; the errors are pinned: test_mms_segregation_thickening_layer_q1.)
  m_e = (1 - xi) (1.5 + 0.2 xi + 0.1 cos s) + m_top: m_top = 0 is the physical free
      surface (P -> 0); m_top = 0.3 lifts the pressure off zero (see the coupled tests).

Theory: Q1 L2 2, H1 1. Q2: L2 3 / H1 2 in the cross-stream direction xi; in x
the equations are pure transport (no x-diffusion) and the continuous Galerkin
method, like for u' = s in 1D, is only second order in L2 for even degree
(P1: 2, P2: 2, P3: 4; checked in 1D). Both are asserted separately.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
import ufl
from dolfinx import fem
from figures import TOL_ORDER
from mpi4py import MPI

from chutefem.fem import box, forms
from chutefem.fem.columns import Reduction
from chutefem.fem.discretisation import Discretisation
from chutefem.fem.mesh import TAGS, MeshSpec, create_mesh
from chutefem.fem.newton import NewtonSolver
from chutefem.fem.problem import ReducedProblem
from chutefem.loading import load_case
from chutefem.model.physics import expit, logit

L_MMS = 20.0


class MMSNewtonFailure(RuntimeError):
    """The discrete MMS problem did not converge: a broken solve, never an expected order defect."""
COMPONENTS = {"momentum": ("u",), "segregation": ("g",), "continuity": ("om",), "flow": ("u", "h"),
              "coupled": ("u", "g", "m", "h")}
SOLO = ("momentum", "segregation", "continuity")  # one operator on prescribed fields


# -- manufactured state --------------------------------------------------------

def manufactured(msh, m_top: float = 0.0, thickening: bool = False, kinematic: bool = False) -> dict:
    x, xi = ufl.SpatialCoordinate(msh)
    s = ufl.pi * x / L_MMS
    b = 0.5 * ufl.cos(2.0 * s)
    h = 10.0 * (1.0 + (-0.15 if thickening else 0.15) * ufl.cos(s))
    # kinematic: a chosen so that the volume flux int h u dxi = 40 is constant, hence W(1) = 0 (the
    # kinematic condition of the physical problem; otherwise the surface is an inflow boundary)
    a = 1.5 * (40.0 / h - b / 30.0) if kinematic else 5.0 + ufl.sin(s)
    u = a * (2.0 * xi - xi**2) + b * xi**2 * (1.0 - xi) ** 2
    f = 0.5 + 0.25 * ufl.sin(s + 0.5) * ufl.cos(ufl.pi * xi)
    m = (1.0 - xi) * (1.5 + 0.2 * xi + 0.1 * ufl.cos(s)) + m_top
    # the mapped vertical velocity of continuity: W = -int_0^xi d(h u)/dx dxi'
    def W(z):
        return -((h * a).dx(0) * (z**2 - z**3 / 3) + (h * b).dx(0) * (z**3 / 3 - z**4 / 2 + z**5 / 5))

    # omf: the box scheme's face velocities, W on the face above each node (box.continuity): half a
    # cell up in xi, and at the surface node W(1) itself (the top control volume is half a cell), the
    # shift linear in the top cell; the scheme reads om at cell midpoints and om_xi, to O(dxi^2) here
    omf = W(xi + 0.5 * ufl.min_value(ufl.Jacobian(msh)[1, 1], 1.0 - xi))
    return {"u": u, "f": f, "g": logit(f, ufl), "h": h, "m": m, "xi": xi, "om": W(xi), "omf": omf}


def exact_fields(ex: dict, scene: str, laws, msh, transport: str = "paper") -> forms.Fields:
    """The Fields of the manufactured state, built like forms.split builds them from w."""
    xi, u, h = ex["xi"], ex["u"], ex["h"]
    cons = dict(om=ex["om"], om_faces=ex["omf"], conservative=True) if transport == "conservative" else {}
    if scene == "flow":
        m = 1.0 - xi
        return forms.Fields(u=u, h=h, rho=1.0, P=laws.pressure(h * m), gd=u.dx(1) / h, xi=xi, m=m,
                            rho_stress=1.0, mesh=msh, **cons)
    rho = laws.rho([ex["f"]])
    return forms.Fields(u=u, h=h, rho=rho, P=laws.pressure(h * ex["m"]), gd=u.dx(1) / h, xi=xi,
                        g=(ex["g"],), f=(ex["f"],), m=ex["m"], rho_stress=rho, mesh=msh, **cons)


# -- one discrete MMS problem ----------------------------------------------------

def mms_solve(scene: str, nx: int, nxi: int, degree: int = 1, m_top: float = 0.0, supg: bool = False,
              thickening: bool = False, transport: str = "paper", scheme: str = "galerkin") -> dict:
    case = load_case(None, ["scene=flow"] if scene == "flow" else [])
    laws = case.laws()
    disc = Discretisation("flow" if scene == "flow" else "coupled", transport, scheme, degree, supg)
    msh, tags = create_mesh(MeshSpec(L_MMS, nx, nxi), MPI.COMM_SELF)
    ds_out = forms.outlet_measure(msh, tags, TAGS["outlet"], disc)
    ex = manufactured(msh, m_top, thickening, kinematic=transport == "conservative")
    comps = COMPONENTS[scene] if scene in SOLO else disc.components
    shape = (len(comps),) if len(comps) > 1 else ()
    V = fem.functionspace(msh, ("Lagrange", degree, shape))
    w = fem.Function(V)
    dx = forms.volume_measure(msh, disc)
    ds_top = forms.surface_measure(msh, tags, TAGS["surface"])
    fe = exact_fields(ex, "flow" if scene == "flow" else "coupled", laws, msh, transport)
    if scene == "momentum":
        v = ufl.TestFunction(V)
        fw = forms.Fields(u=w, h=ex["h"], rho=fe.rho, P=fe.P, gd=w.dx(1) / ex["h"], xi=ex["xi"],
                          rho_stress=fe.rho, mesh=msh)
        F = forms.momentum(fw, v, laws, dx, supg, degree) - forms.momentum(fe, v, laws, dx, supg, degree)
    elif scene == "segregation":
        v = ufl.TestFunction(V)
        fw = forms.Fields(u=ex["u"], h=ex["h"], rho=laws.rho([expit(w, ufl)]), P=fe.P, gd=fe.gd, xi=ex["xi"],
                          g=(w,), f=(expit(w, ufl),), m=fe.m, rho_stress=fe.rho, mesh=msh)
        if scheme == "box":
            F = box.species(fw, (v,), laws, msh, ds_top) - box.species(fe, (v,), laws, msh, ds_top)
        else:
            ms = forms.Measures(dx)
            F = forms.segregation(fw, v, laws, ms, supg, degree) - forms.segregation(fe, v, laws, ms, supg, degree)
    elif scene == "continuity":
        # W alone from the EXACT u and h: what the continuity projection does by itself
        v = ufl.TestFunction(V)
        fw = forms.Fields(u=ex["u"], h=ex["h"], rho=fe.rho, P=fe.P, gd=fe.gd, xi=ex["xi"], om=w, conservative=True,
                          mesh=msh)
        F = forms.continuity(fw, v, dx) - forms.continuity(fe, v, dx)
    else:
        # the package's full residual of the scene, minus the same pieces at the exact state
        Q = 1.0
        F = forms.residual(w, laws, Q, disc, tags)
        t = ufl.TestFunction(V)
        dx_ = forms.volume_measure(msh, disc)
        dxq, dxq_f = forms.column_measures(msh, disc)
        Fe = forms.momentum(fe, t[0], laws, dx_, supg, degree)
        if scene == "coupled" and scheme == "box" and transport == "conservative":
            Fe += box.conservative_species(fe, (t[1],), laws, msh) + forms.overburden(fe, t[2], dx_)
            Fe += box.continuity(fe, t[comps.index("omf")], msh)
        elif scene == "coupled" and scheme == "box":
            Fe += box.species(fe, (t[1],), laws, msh, ds_top) + forms.overburden(fe, t[2], dx_)
        elif scene == "coupled":
            Fe += (forms.segregation(fe, t[1], laws, forms.Measures(dx_, dxq, dxq_f, ds_out), supg, degree)
                   + forms.overburden(fe, t[2], dx_))
        if "om" in comps:
            Fe += forms.continuity(fe, t[comps.index("om")], dx_)
        Fe += forms.flux_constraint(fe, t[len(comps) - 1], laws, Q, dxq, dxq_f)
        F = F - Fe
    has_h = "h" in comps
    red = Reduction(V, has_h=has_h)

    # initial guess and Dirichlet data from the nodal interpolant of the exact state
    vec = ufl.as_vector([ex[c] for c in comps]) if shape else ex[comps[0]]
    w.interpolate(fem.Expression(vec, V.element.interpolation_points))
    bs = red.bs
    nodal = w.x.array[: red.n_own * bs].reshape(-1, bs).copy()
    xr = red.create_reduced_vector()
    a = xr.getArray()
    nonh = a[: red.nnon].reshape(-1, bs - red.nh)
    nonh[:] = nodal[:, : bs - red.nh]
    if has_h:
        hcol = np.array([nodal[red.col_of_node == j, bs - 1].mean() for j in range(red.ncol)])
        a[red.nnon:] = hcol[red.cstart:red.cend]
    X = red.coords_own
    inlet = np.flatnonzero(np.abs(X[:, 0]) < 1e-10)
    base = np.flatnonzero(np.abs(X[:, 1]) < 1e-10)
    surf = np.flatnonzero(np.abs(X[:, 1] - 1.0) < 1e-10)
    idx = []
    if "u" in comps:  # u = u_e at the inlet and on the base
        idx += list(red.red_local(np.union1d(inlet, base), comps.index("u")))
    if "g" in comps:  # f = f_e at the inlet
        idx += list(red.red_local(inlet, comps.index("g")))
    if "m" in comps:  # m = m_e(1) at the free surface
        idx += list(red.red_local(surf, comps.index("m")))
    if "om" in comps:  # W = 0 at the base
        idx += list(red.red_local(base, comps.index("om")))
    if has_h:  # h(0) = h_e(0)
        idx += list(red.h_local([0]))
    idx = np.array(idx, dtype=np.int32)
    val = a[idx].copy()
    # start away from the solution (3 % interior perturbation, 1 % on h)
    a[: red.nnon] *= 1.03
    if has_h:
        a[red.nnon:] *= 1.01
    del a
    newton = NewtonSolver(ReducedProblem(w, F, red, idx, val),
                          options={"snes_rtol": 1e-11, "snes_atol": 1e-12, "snes_max_it": 20},
                          prefix=f"mms_{scene}_{degree}_{nx}x{nxi}_{int(1000 * m_top)}_{scheme}_")
    its, reason = newton.solve(xr)
    if reason <= 0:
        raise MMSNewtonFailure(f"MMS Newton failed ({scene}, {nx}x{nxi}, degree {degree}): reason {reason}")

    dxe = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 2 * degree + 6})

    def norm(e):
        return float(np.sqrt(fem.assemble_scalar(fem.form(ufl.inner(e, e) * dxe))))

    def part(c):
        return w[comps.index(c)] if shape else w

    out = {"iterations": int(its)}
    if "u" in comps:
        out["u_L2"] = norm(part("u") - ex["u"])
        out["u_H1"] = norm(ufl.grad(part("u") - ex["u"]))
    if "g" in comps:
        fh = expit(part("g"), ufl)
        out["f_L2"] = norm(fh - ex["f"])
        out["f_H1"] = norm(ufl.grad(fh - ex["f"]))
        out.update(nodal_f_errors(msh, fh, ex["f"]))
    if "m" in comps:
        out["m_L2"] = norm(part("m") - ex["m"])
    if "om" in comps:
        out["om_L2"] = norm(part("om") - ex["om"])
    if "omf" in comps:  # at the cells' midpoints, the faces: the face velocity against W there
        mid = ufl.Measure("dx", domain=msh, metadata={"quadrature_rule": "custom",
                                                      "quadrature_points": np.array([[0.5, 0.5]]),
                                                      "quadrature_weights": np.array([1.0])})
        e = box.face_velocity(part("omf"), msh) - ex["om"]
        out["omf_L2"] = float(np.sqrt(fem.assemble_scalar(fem.form(e * e * mid))))
    if has_h:
        out["h_L2"] = norm(part("h") - ex["h"]) / np.sqrt(L_MMS)  # RMS over x (H is column-constant)
        xr_h = red.gather_columns(newton.x)
        s = np.pi * red.xcol / L_MMS
        out["h_max"] = float(np.max(np.abs(xr_h - 10.0 * (1.0 + (-0.15 if thickening else 0.15) * np.cos(s)))))
    return out


def nodal_f_errors(msh, fh, fe) -> dict:
    """Max |f_h - f_e| over the nodes below the surface and over the surface nodes (inlet nodes,
    Dirichlet, left out): the box scheme's two node kinds converge at different orders."""
    V1 = fem.functionspace(msh, ("Lagrange", 1))
    vals = []
    for expr in (fh, fe):
        fn = fem.Function(V1)
        fn.interpolate(fem.Expression(expr, V1.element.interpolation_points))
        vals.append(fn.x.array)
    X = V1.tabulate_dof_coordinates()
    err = np.abs(vals[0] - vals[1])
    free = np.abs(X[:, 0]) > 1e-10
    top = np.abs(X[:, 1] - 1.0) < 1e-10
    return {"f_node_below": float(err[free & ~top].max()), "f_node_surface": float(err[free & top].max())}


def slope(errs, key):
    """Least-squares order: minus the slope of log2(error) against the refinement level."""
    e = np.log2([x[key] for x in errs])
    return float(-np.polyfit(np.arange(e.size), e, 1)[0])


def study(scene, meshes, degree=1, m_top=0.0, supg=False, thickening=False, transport="paper", scheme="galerkin"):
    """Errors on each mesh and observed orders log2(e_k / e_{k+1}) (meshes halve the cell size)."""
    errs = [mms_solve(scene, nx, nxi, degree, m_top, supg, thickening, transport, scheme) for nx, nxi in meshes]
    keys = [k for k in errs[0] if k != "iterations"]
    orders = {k: np.log2(np.array([e[k] for e in errs[:-1]]) / np.array([e[k] for e in errs[1:]])) for k in keys}
    return errs, orders


def check_orders(figures, orders, expected: dict, start: int = 0) -> None:
    """Every successive order from refinement ``start`` on within TOL_ORDER of its expected value."""
    since = f" (from refinement {start + 1})" if start else ""
    for key, theory in expected.items():
        figures.order(f"{label(key)} orders{since}", orders[key][start:], theory)


def label(key: str) -> str:
    """A figure's name on the page: u_L2 -> u L2, f_node_surface -> f at the surface nodes."""
    names = {"f_node_below": "f at the nodes below the surface (max)", "f_node_surface": "f at the surface nodes (max)",
             "om_L2": "W L2", "omf_L2": "W_f L2", "h_max": "h max"}
    return names.get(key, key.replace("_", " "))


def pin_finest(figures, errs, keys, mesh) -> None:
    """The finest mesh's errors: deterministic discretisation errors, pinned."""
    for key in keys:
        figures.pin(f"{label(key)} error on {mesh[0]} x {mesh[1]}", errs[-1][key])


Q1_MESHES = [(8, 4), (16, 8), (32, 16), (64, 32)]


# -- Q1 ------------------------------------------------------------------------

def test_mms_momentum_h_prescribed_q1(figures):
    """Q1 momentum, h prescribed (8 x 4 .. 64 x 32)."""
    errs, orders = study("momentum", Q1_MESHES)
    check_orders(figures, orders, {"u_L2": 2.0, "u_H1": 1.0})
    pin_finest(figures, errs, ["u_L2"], Q1_MESHES[-1])


def test_mms_segregation_h_prescribed_q1(figures):
    """Q1 segregation (logit Galerkin), u and h prescribed (8 x 4 .. 64 x 32)."""
    errs, orders = study("segregation", Q1_MESHES)
    check_orders(figures, orders, {"f_L2": 2.0, "f_H1": 1.0})
    pin_finest(figures, errs, ["f_L2"], Q1_MESHES[-1])


def test_mms_flow_h_free_q1(figures):
    """Q1 flow, h free: forms.residual('flow'), u and h(x) through the flux constraint and the column reduction."""
    errs, orders = study("flow", Q1_MESHES)
    check_orders(figures, orders, {"u_L2": 2.0, "u_H1": 1.0, "h_L2": 2.0, "h_max": 2.0})
    pin_finest(figures, errs, ["u_L2", "h_L2"], Q1_MESHES[-1])


def test_mms_coupled_h_free_q1_lifted_surface(figures):
    """Q1 coupled (logit Galerkin), h free, the surface lifted (m(1) = 0.3, P > 0 at xi = 1): every law regular."""
    errs, orders = study("coupled", Q1_MESHES, m_top=0.3)
    check_orders(figures, orders, {"u_L2": 2.0, "u_H1": 1.0, "f_L2": 2.0, "f_H1": 1.0, "m_L2": 2.0, "h_L2": 2.0})
    pin_finest(figures, errs, ["u_L2", "f_L2", "h_L2"], Q1_MESHES[-1])


# -- the box species scheme (fem/box.py) ----------------------------------------
#
# Theory for these vertex-centred finite volumes with Q1 in x: order 2 at the nodes, L2 2, H1 1.
# What the scheme gives (measured at commit 8f16d34, asserted below): 2 at every node below the
# surface, but 1 at the surface nodes, hence L2 1 + 1/2 = 1.5 (a first-order error over a top cell
# of width dxi) and H1 1/2, approached from above (H1 0.62-0.79 on these meshes). The cause is the
# packed-top surface closure, G_s = -h' f_N^p (model/closures.surface_trace): it is built for the
# paper's surface, where S ~ 1/P is infinite and f(1) = 0 unless the top is packed, so it lets no
# heavy grains out for f_N < 0.7; at a surface where S is bounded (every manufactured state here,
# m_top = 0.3 too) the top control volume then balances its upwind mesh-motion inflow by its own
# O(dxi) transport only. Shown by test_mms_box_species_regular_surface_trace: the same scheme with
# the trace f(1) = f_N (the outflow of a surface with bounded S) is second order everywhere. The
# donor-cell mesh-motion flux is not the cause (it is kept there), and with h' = 0 (no mesh
# motion, no closure term) the box f is second order at every node too (measured 2.00 / 1.98).

BOX_SEG_MESHES = Q1_MESHES + [(128, 64)]
BOX_COUPLED_MESHES = Q1_MESHES[1:] + [(128, 64)]


def _box_study(scene, m_top):
    return study(scene, BOX_SEG_MESHES if scene == "segregation" else BOX_COUPLED_MESHES, m_top=m_top, scheme="box")


@pytest.mark.parametrize("scene,m_top", [("segregation", 0.0), ("segregation", 0.3), ("coupled", 0.3)])
def test_mms_box_species_q1(scene, m_top, figures):
    """Box species scheme (numerics.species_scheme = box), h free in the coupled scene: theory below the surface, the
    closure's named defect at it.

    The segregation scene on 8x4 .. 128x64, the coupled one on 16x8 .. 128x64 (its 8x4 level is
    pre-asymptotic). From the second refinement on: u, m, h at theory (2 / 1); f at the nodes
    below the surface at theory (2); the surface closure's defect (see above): surface nodes at
    order 1, f L2 at 1.5; and f H1 at 0.5 on the last refinement."""
    errs, orders = _box_study(scene, m_top)
    expected = {"f_node_below": 2.0, "f_node_surface": 1.0, "f_L2": 1.5}
    if scene == "coupled":
        expected.update({"u_L2": 2.0, "u_H1": 1.0, "m_L2": 2.0, "h_L2": 2.0, "h_max": 2.0})
    check_orders(figures, orders, expected, start=1)
    figures.order("f H1 order (last refinement)", orders["f_H1"][-1], 0.5)
    pin_finest(figures, errs, ["f_L2", "f_node_below", "f_node_surface"], (128, 64))


@pytest.mark.parametrize("scene", ["segregation", "coupled"])
def test_mms_box_species_regular_surface_trace(scene, monkeypatch, figures):
    """The cause of the box scheme's order 1 at the surface, the packed-top closure: with the trace f(1) = f_N it is
    at theory.

    f(1) = f_N, monkeypatched into fem/box.py, is the outflow of a surface where S is bounded;
    on the regular surface m_top = 0.3 the same scheme converges at theory from the second
    refinement on: f L2 2, H1 1, the nodes below the surface 2, and the segregation scene's
    surface nodes reach 2 on the last refinement (the coupled ones still rising: not asserted)."""
    monkeypatch.setattr(box, "surface_traces", lambda f_top, groups: f_top)
    errs, orders = _box_study(scene, 0.3)
    check_orders(figures, orders, {"f_L2": 2.0, "f_H1": 1.0, "f_node_below": 2.0}, start=1)
    if scene == "segregation":
        figures.order("f at the surface nodes (max) order (last refinement)", orders["f_node_surface"][-1], 2.0)
    else:
        figures.note("f at the surface nodes (max) orders", orders["f_node_surface"], "still rising on these meshes")
    pin_finest(figures, errs, ["f_L2"], (128, 64))


def test_mms_box_species_q1_coupled_free_surface(figures):
    """A defect, pinned: the box scheme, coupled, with the physical free surface m(1) = 0 converges to 64 x 32, then
    stalls.

    The error below the surface rises again at 128 x 64. Like the logit-Galerkin defect below,
    consistent with the discrete S = |gd_h| / (mu P_h) of the top cell, unbounded as P_h -> 0
    where the manufactured S is bounded: the segregation scene (exact P and gd prescribed) and
    m_top = 0.3 converge. The errors of every level are pinned, so that a change of the defect
    (a fix included) fails here and asks for the page to be updated."""
    errs, orders = _box_study("coupled", 0.0)
    for key in ("f_node_below", "f_node_surface", "f_L2"):
        figures.pin(f"{label(key)} error, 16 x 8 .. 128 x 64", [e[key] for e in errs])
    figures.note("f at the nodes below the surface (max) orders", orders["f_node_below"], "the pins hold the stall")


@pytest.mark.parametrize("scene", ["flow", "coupled"])
def test_mms_conservative_transport_q1(scene, figures):
    """Conservative transport (logit Galerkin): u, h, m at theory; W, from the x-derivative of u_h, at 1.5.

    model.transport = conservative: the W field of continuity, W u_xi in the momentum, the
    species equation in divergence form (x-term by parts with the column rule), h from the
    volume flux. The manufactured flow has a constant volume flux (W(1) = 0, the kinematic
    condition). W is below theory, at 1.5, because W = -int_0^xi (h u_h)_x dxi carries the
    x-derivative of the Galerkin u_h (its L2 error is first order; the column integral gains a
    half): test_mms_continuity_alone_q1 gives the same continuity form with the exact u at 2.
    f, transported by W, converges at least at W's order (still rising on these meshes; its max
    nodal error is first order): at least 1.5 - 0.15 on the last two refinements."""
    errs, orders = study(scene, Q1_MESHES, m_top=0.3 if scene == "coupled" else 0.0, transport="conservative")
    keys = {"u_L2": 2.0, "u_H1": 1.0, "h_L2": 2.0, "om_L2": 1.5}
    if scene == "coupled":
        keys["m_L2"] = 2.0
    check_orders(figures, orders, keys)
    if scene == "coupled":
        figures.above("f L2 orders (from refinement 2)", orders["f_L2"][1:], 1.5 - TOL_ORDER)
        pin_finest(figures, errs, ["f_L2"], Q1_MESHES[-1])
    pin_finest(figures, errs, ["u_L2", "om_L2"], Q1_MESHES[-1])


def test_mms_continuity_alone_q1(figures):
    """Continuity alone, from the exact u and h: W at theory (L2 2), so the 1.5 above comes from u_h's x-derivative."""
    errs, orders = study("continuity", Q1_MESHES, transport="conservative")
    check_orders(figures, orders, {"om_L2": 2.0})
    pin_finest(figures, errs, ["om_L2"], Q1_MESHES[-1])


def test_mms_coupled_h_free_q1_free_surface(figures):
    """A defect, pinned: logit Galerkin, coupled, with m(1) = 0 at the free surface, f does not converge.

    The discrete S = |gd_h|/(mu P_h) is unbounded in the top cell (Q1: u_h,xi is constant
    across the cell while P_h -> 0 linearly), even though the manufactured S is bounded. The
    errors of every level are pinned (a change of the defect fails here)."""
    errs, orders = study("coupled", [(8, 4), (16, 8), (32, 16)], m_top=0.0)
    figures.pin("f L2 error, 8 x 4 .. 32 x 16", [e["f_L2"] for e in errs])
    figures.pin("u L2 error, 8 x 4 .. 32 x 16", [e["u_L2"] for e in errs])
    figures.note("f L2 orders", orders["f_L2"], "the pins hold the defect")


def test_mms_segregation_thickening_layer_q1(figures):
    """A model property, pinned: on a thickening layer (h' > 0) the surface is an inflow boundary and f converges far
    below order 2.

    The mapped transport velocity (h u, -xi h' u) enters the domain through xi = 1, where
    D = b|gd| -> 0; the free surface then carries only the natural zero-flux condition. The
    errors of every level are pinned (a change fails here)."""
    errs, orders = study("segregation", Q1_MESHES, thickening=True)
    figures.pin("f L2 error, 8 x 4 .. 64 x 32", [e["f_L2"] for e in errs])
    figures.note("f L2 orders", orders["f_L2"], "the pins hold the defect")


@pytest.mark.parametrize("scene,m_top,keys", [
    ("flow", 0.0, {"u_L2": 2.0, "u_H1": 1.0, "h_L2": 2.0}),
    ("coupled", 0.3, {"u_L2": 2.0, "u_H1": 1.0, "f_L2": 2.0, "f_H1": 1.0, "h_L2": 2.0}),
])
def test_mms_supg_q1(scene, m_top, keys, figures):
    """SUPG (numerics.supg): the stabilised forms are consistent, so the orders are theory's."""
    errs, orders = study(scene, Q1_MESHES, m_top=m_top, supg=True)
    check_orders(figures, orders, keys)
    pin_finest(figures, errs, ["u_L2"], Q1_MESHES[-1])


def test_mesh_reference_axes_align_with_x_and_xi():
    """Discretisation.column_rule (Gauss-Lobatto in reference x) and the SUPG cell sizes (J[0,0], J[1,1])
    assume that the reference axes of every cell are (x, xi). True for the gmsh mesh of
    mesh.py; false e.g. for dolfinx.mesh.create_rectangle (J = [[0, dx], [dxi, 0]]), where the
    column rule would be Lobatto in xi and the SUPG tau would vanish."""
    msh, _ = create_mesh(MeshSpec(L_MMS, 8, 4), MPI.COMM_SELF)
    Q = fem.functionspace(msh, ("DG", 0, (2, 2)))
    J = fem.Function(Q)
    J.interpolate(fem.Expression(ufl.Jacobian(msh), Q.element.interpolation_points))
    J = J.x.array.reshape(-1, 2, 2)
    assert np.allclose(J[:, 0, 1], 0.0) and np.allclose(J[:, 1, 0], 0.0)
    assert np.allclose(J[:, 0, 0], L_MMS / 8) and np.allclose(J[:, 1, 1], 0.25)


# -- Q2 ------------------------------------------------------------------------

Q2_XI_MESHES = [(64, 4), (128, 8), (256, 16), (512, 32)]  # xi-error dominated
Q2_X_MESHES = [(2, 8), (4, 16), (8, 32), (16, 64)]  # x-error dominated


@pytest.mark.slow
@pytest.mark.parametrize("scene,keys", [("momentum", ("u_L2", "u_H1")), ("segregation", ("f_L2", "f_H1"))])
def test_mms_q2_cross_stream_order_three(scene, keys, figures):
    """Q2 across the layer, meshes 64 x 4 .. 512 x 32 (the xi error dominant): least-squares orders L2 3, H1 2."""
    errs, orders = study(scene, Q2_XI_MESHES, degree=2)
    for key in keys:
        figures.order(f"{label(key)} least-squares order", slope(errs, key), 3.0 if key.endswith("L2") else 2.0)
        figures.note(f"{label(key)} orders", orders[key], "the least-squares order is")
    pin_finest(figures, errs, keys[:1], Q2_XI_MESHES[-1])


@pytest.mark.slow
def test_mms_q2_along_stream_order_two_galerkin_transport(figures):
    """Q2 along the layer (2 x 8 .. 16 x 64): pure transport in x, so even-degree Galerkin is second order in L2."""
    errs, orders = study("momentum", Q2_X_MESHES, degree=2)
    check_orders(figures, orders, {"u_L2": 2.0})
    pin_finest(figures, errs, ["u_L2"], Q2_X_MESHES[-1])


# -- the mapped weak forms ARE the physical equations ------------------------------
#
# A weak MMS cannot see a wrong equation (F(w_e) is subtracted whatever F is).
# Here the forms are checked against the strong equations of docs/model.md written
# in PHYSICAL coordinates (x, y), differentiated by UFL with x and y as
# independent variables (ufl.variable / ufl.diff), no mapping formula used:
#   momentum     phi rho u du/dx|_y - phi rho sin(theta) - d tau/dy
#   segregation  u df/dx|_y - d/dy [S f (1 - f) + D df/dy]
# Integrating by parts in y (dy = h dxi), for every test function v
#   F(w_e; v) = int h R v dxi dx + int_{xi = 0, 1} flux v n_xi ds.

class _NoSlope(forms.Fields):
    """A mutant: the forms without the -xi h'/h d/dxi part of d/dx|_y (must be detected)."""

    @property
    def hp(self):
        return 0.0


def _physical_state(X, Y, H):
    s = ufl.pi * X / L_MMS
    eta = Y / H
    u = (5.0 + ufl.sin(s)) * (2.0 * eta - eta**2) + 0.3 * Y
    f = 0.5 + 0.25 * ufl.sin(s + 0.5) * ufl.cos(ufl.pi * eta)
    m = (H - Y) * (1.5 + 0.1 * ufl.cos(s)) + 3.0  # overburden in y; P > 0 keeps every law smooth
    return u, f, m


# the degree-12 rule's own error on these non-polynomial integrands sets the mismatch (measured 1.6e-12
# momentum, 4.1e-11 segregation); the bounds 1.5x of it
STRONG_MISMATCH = {"momentum": 2.4e-12, "segregation": 6e-11}


@pytest.mark.parametrize("operator", list(STRONG_MISMATCH))
def test_weak_forms_are_the_mapped_physical_equations(operator, figures):
    """The weak forms against the physical strong equations written independently in UFL, and a mutant.

    The mutant drops the -xi h'/h d/dxi part of d/dx at fixed y: the check must see it."""
    laws = load_case(None, []).laws()
    msh, _ = create_mesh(MeshSpec(L_MMS, 8, 4), MPI.COMM_SELF)
    x, xi = ufl.SpatialCoordinate(msh)

    def height(X):
        return 10.0 * (1.0 + 0.15 * ufl.cos(ufl.pi * X / L_MMS))

    # physical side: X, Y independent
    X = ufl.variable(x)
    Y = ufl.variable(xi * height(x))
    u, f, m = _physical_state(X, Y, height(X))
    P, rho = laws.K * laws.phi * m, laws.rho([f])
    gd = ufl.diff(u, Y)
    if operator == "momentum":
        flux = laws.shear_stress(gd, P, rho, ufl)
        R = laws.phi * rho * (u * ufl.diff(u, X) - laws.sin) - ufl.diff(flux, Y)
    else:
        flux = (laws.segregation_coefficient(gd, P, rho, laws.r - 1.0, ufl) * f * (1.0 - f)
                + laws.diffusivity(gd, ufl) * ufl.diff(f, Y))
        R = u * ufl.diff(f, X) - ufl.diff(flux, Y)
    # mapped side: the same functions of (x, xi); the forms take the derivatives
    h = height(x)
    um, fm, mm = _physical_state(x, xi * h, h)
    kw = dict(u=um, h=h, rho=laws.rho([fm]), P=laws.K * laws.phi * mm, gd=um.dx(1) / h, xi=xi, f=(fm,),
              rho_stress=laws.rho([fm]), mesh=msh)
    V = fem.functionspace(msh, ("Lagrange", 1))
    v = ufl.TestFunction(V)
    dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 12})
    ds = ufl.Measure("ds", domain=msh, metadata={"quadrature_degree": 12})
    n = ufl.FacetNormal(msh)
    op = forms.momentum if operator == "momentum" else forms.segregation
    strong = fem.assemble_vector(fem.form(h * R * v * dx + flux * v * n[1] * ds)).array
    measure = dx if operator == "momentum" else forms.Measures(dx)
    weak = fem.assemble_vector(fem.form(op(forms.Fields(**kw), v, laws, measure))).array
    mutant = fem.assemble_vector(fem.form(op(_NoSlope(**kw), v, laws, measure))).array
    rel = np.linalg.norm(weak - strong) / np.linalg.norm(strong)
    rel_mutant = np.linalg.norm(mutant - strong) / np.linalg.norm(strong)
    figures.below("relative mismatch, weak against strong", rel, STRONG_MISMATCH[operator])
    figures.pin("relative mismatch of the mutant", rel_mutant)  # the check is able to fail


# -- backward Euler in x (numerics.species_x: euler, the default) ----------------------------
#
# Both box schemes along x as the solver runs them: first order in x, so order 1 on these meshes
# (x and xi halved together). Measured, coupled, m_top = 0.3, 16x8 .. 128x64:
# * conservative transport (box.conservative_species, its face velocities omf): f L2 1.00, 0.99,
#   0.97; omf L2 0.96, 0.98, 0.99; m L2 0.97, 0.99, 1.00; u L2 1.35, 1.09, 1.01 (rho(f) feeds the
#   first-order f into u); h L2 2.06, 2.06, 1.72 (falling towards 1). The surface nodes converge
#   slowly (orders 0.56, 0.41, 0.28: not at order on these meshes; not understood, left open).
# * paper transport (box.species, euler) with the regular trace f(1) = f_N (as in
#   test_mms_box_species_regular_surface_trace): f L2 0.89, 0.96, nodes below 0.81, 0.92, surface
#   nodes 0.90, 0.94 on 16x8 .. 64x32. With the packed-top closure instead, the surface nodes do
#   not converge in this MMS at all (error 0.258, 0.256, 0.249): the closure, built for a surface
#   where S is infinite, against a manufactured surface where it is bounded (with Galerkin in x the
#   same closure gives order 1 there; the physical cases are checked against the marching solver).

def test_mms_conservative_box_q1(figures):
    """Conservative transport on its box scheme (the default; backward Euler in x), coupled, m(1) = 0.3: first order
    in x.

    16 x 8 .. 128 x 64 (x and xi halved together). The surface nodes converge slowly, below
    order 1 (not understood): their errors are pinned level by level, a change fails."""
    errs, orders = study("coupled", BOX_COUPLED_MESHES, m_top=0.3, transport="conservative", scheme="box")
    check_orders(figures, orders, {"f_L2": 1.0, "omf_L2": 1.0, "m_L2": 1.0, "u_L2": 1.0}, start=1)
    figures.pin("f at the surface nodes (max) error, 16 x 8 .. 128 x 64", [e["f_node_surface"] for e in errs])
    figures.note("f at the surface nodes (max) orders", orders["f_node_surface"], "the pins hold them")
    pin_finest(figures, errs, ["f_L2"], (128, 64))


def test_mms_box_species_euler_regular_surface_trace(monkeypatch, figures):
    """The paper's box scheme with backward Euler in x and the regular trace f(1) = f_N, coupled, m(1) = 0.3: first
    order in x.

    16 x 8 .. 64 x 32. With the packed-top closure instead the surface nodes do not converge in
    this manufactured state (the closure, built for a surface where S is infinite, against one
    where it is bounded): those errors are pinned too."""
    euler = box.species
    with monkeypatch.context() as patch:
        patch.setattr(box, "species", lambda fl, tests, laws, mesh, ds_top, x_scheme="galerkin", groups=None:
                      euler(fl, tests, laws, mesh, ds_top, "euler"))
        closure = study("coupled", BOX_COUPLED_MESHES[:-1], m_top=0.3, scheme="box")[0]
        patch.setattr(box, "surface_traces", lambda f_top, groups: f_top)
        errs, orders = study("coupled", BOX_COUPLED_MESHES[:-1], m_top=0.3, scheme="box")
    check_orders(figures, orders, {"f_L2": 1.0, "f_node_below": 1.0, "f_node_surface": 1.0}, start=1)
    pin_finest(figures, errs, ["f_L2"], (64, 32))
    figures.pin("packed-top closure: f at the surface nodes (max) error, 16 x 8 .. 64 x 32",
                [e["f_node_surface"] for e in closure])
