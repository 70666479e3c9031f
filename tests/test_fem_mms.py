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
      8x4 .. 64x32: f L2 0.36 / 0.12 / 0.38, u L2 1.45 / 1.60 / 1.71; pinned by an xfail.)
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
from mpi4py import MPI

from chutefem.config import load_case
from chutefem.fem import box, forms
from chutefem.fem.columns import Reduction
from chutefem.fem.mesh import TAGS, MeshSpec, create_mesh
from chutefem.fem.newton import Constraints, ReducedNewton
from chutefem.model.physics import expit, logit

L_MMS = 20.0
TOL_ORDER = 0.15
COMPONENTS = {"momentum": ("u",), "segregation": ("g",), "flow": ("u", "h"), "coupled": ("u", "g", "m", "h")}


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
    om = -((h * a).dx(0) * (xi**2 - xi**3 / 3) + (h * b).dx(0) * (xi**3 / 3 - xi**4 / 2 + xi**5 / 5))
    return {"u": u, "f": f, "g": logit(f, ufl), "h": h, "m": m, "xi": xi, "om": om}


def exact_fields(ex: dict, scene: str, laws, msh, transport: str = "paper") -> forms.Fields:
    """The Fields of the manufactured state, built like forms.split builds them from w."""
    xi, u, h = ex["xi"], ex["u"], ex["h"]
    cons = dict(om=ex["om"], conservative=True) if transport == "conservative" else {}
    if scene == "flow":
        m = 1.0 - xi
        return forms.Fields(u=u, h=h, rho=1.0, P=laws.pressure(h * m), gd=u.dx(1) / h, xi=xi, m=m,
                            rho_stress=1.0, mesh=msh, **cons)
    rho = laws.rho(ex["f"])
    return forms.Fields(u=u, h=h, rho=rho, P=laws.pressure(h * ex["m"]), gd=u.dx(1) / h, xi=xi,
                        g=ex["g"], f=ex["f"], m=ex["m"], rho_stress=rho, mesh=msh, **cons)


# -- one discrete MMS problem ----------------------------------------------------

def mms_solve(scene: str, nx: int, nxi: int, degree: int = 1, m_top: float = 0.0, supg: bool = False,
              thickening: bool = False, transport: str = "paper", scheme: str = "galerkin") -> dict:
    case = load_case(None, ["scene=flow"] if scene == "flow" else [])
    laws = case.laws()
    msh, tags = create_mesh(MeshSpec(L_MMS, nx, nxi), MPI.COMM_SELF)
    ds_out = forms.outlet_measure(msh, tags, TAGS["outlet"], degree)
    ex = manufactured(msh, m_top, thickening, kinematic=transport == "conservative")
    comps = COMPONENTS[scene] if scene in ("momentum", "segregation") else forms.components(scene, transport)
    shape = (len(comps),) if len(comps) > 1 else ()
    V = fem.functionspace(msh, ("Lagrange", degree, shape))
    w = fem.Function(V)
    dx, _ = forms.measures(msh, degree)
    ds_top = forms.surface_measure(msh, tags, TAGS["surface"])
    fe = exact_fields(ex, "flow" if scene == "flow" else "coupled", laws, msh, transport)
    if scene == "momentum":
        v = ufl.TestFunction(V)
        fw = forms.Fields(u=w, h=ex["h"], rho=fe.rho, P=fe.P, gd=w.dx(1) / ex["h"], xi=ex["xi"],
                          rho_stress=fe.rho, mesh=msh)
        F = forms.momentum(fw, v, laws, dx, supg, degree) - forms.momentum(fe, v, laws, dx, supg, degree)
    elif scene == "segregation":
        v = ufl.TestFunction(V)
        fw = forms.Fields(u=ex["u"], h=ex["h"], rho=laws.rho(expit(w, ufl)), P=fe.P, gd=fe.gd, xi=ex["xi"],
                          g=w, f=expit(w, ufl), m=fe.m, rho_stress=fe.rho, mesh=msh)
        if scheme == "box":
            F = box.species(fw, v, laws, msh, ds_top) - box.species(fe, v, laws, msh, ds_top)
        else:
            ms = forms.Measures(dx)
            F = forms.segregation(fw, v, laws, ms, supg, degree) - forms.segregation(fe, v, laws, ms, supg, degree)
    else:
        # the package's full residual of the scene, minus the same pieces at the exact state
        Q = 1.0
        F = forms.residual(w, laws, Q, forms.Discretisation(scene, transport, scheme, degree, supg), tags)
        t = ufl.TestFunction(V)
        dx_, _ = forms.measures(msh, degree)
        dxq, dxq_f = forms.column_measures(msh, degree, scheme)
        Fe = forms.momentum(fe, t[0], laws, dx_, supg, degree)
        if scene == "coupled" and scheme == "box":
            Fe += box.species(fe, t[1], laws, msh, ds_top) + forms.overburden(fe, t[2], dx_)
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
    newton = ReducedNewton(w, F, red, Constraints(idx, val),
                           prefix=f"mms_{scene}_{degree}_{nx}x{nxi}_{int(1000 * m_top)}_{scheme}_",
                           options={"snes_rtol": 1e-11, "snes_atol": 1e-12, "snes_max_it": 20})
    its, reason = newton.solve(xr)
    assert reason > 0, f"MMS Newton failed ({scene}, {nx}x{nxi}, degree {degree}): reason {reason}"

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
    if "m" in comps:
        out["m_L2"] = norm(part("m") - ex["m"])
    if "om" in comps:
        out["om_L2"] = norm(part("om") - ex["om"])
    if has_h:
        out["h_L2"] = norm(part("h") - ex["h"]) / np.sqrt(L_MMS)  # RMS over x (H is column-constant)
        xr_h = red.gather_columns(newton.xr)
        s = np.pi * red.xcol / L_MMS
        out["h_max"] = float(np.max(np.abs(xr_h - 10.0 * (1.0 + (-0.15 if thickening else 0.15) * np.cos(s)))))
    return out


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


def check_orders(orders, expected: dict, record, label):
    record(label, {k: [round(float(o), 3) for o in v] for k, v in orders.items()})
    for key, theory in expected.items():
        obs = orders[key]
        assert np.all(np.abs(obs - theory) <= TOL_ORDER), f"{label}: {key} orders {np.round(obs, 3)} vs {theory}"


Q1_MESHES = [(8, 4), (16, 8), (32, 16), (64, 32)]


# -- Q1 ------------------------------------------------------------------------

def test_mms_momentum_h_prescribed_q1(record_property):
    errs, orders = study("momentum", Q1_MESHES)
    record_property("errors", errs)
    check_orders(orders, {"u_L2": 2.0, "u_H1": 1.0}, record_property, "orders")
    assert errs[-1]["u_L2"] < 5e-3


def test_mms_segregation_h_prescribed_q1(record_property):
    errs, orders = study("segregation", Q1_MESHES)
    record_property("errors", errs)
    check_orders(orders, {"f_L2": 2.0, "f_H1": 1.0}, record_property, "orders")
    assert errs[-1]["f_L2"] < 1e-3


def test_mms_flow_h_free_q1(record_property):
    """forms.residual('flow'): u and h(x) through the flux constraint and the column reduction."""
    errs, orders = study("flow", Q1_MESHES)
    record_property("errors", errs)
    check_orders(orders, {"u_L2": 2.0, "u_H1": 1.0, "h_L2": 2.0, "h_max": 2.0}, record_property, "orders")


def test_mms_coupled_h_free_q1_lifted_surface(record_property):
    """forms.residual('coupled') with m(1) = 0.3 (P > 0 at xi = 1): every law regular."""
    errs, orders = study("coupled", Q1_MESHES, m_top=0.3)
    record_property("errors", errs)
    check_orders(orders, {"u_L2": 2.0, "u_H1": 1.0, "f_L2": 2.0, "f_H1": 1.0, "m_L2": 2.0, "h_L2": 2.0},
                 record_property, "orders")


@pytest.mark.parametrize("scene,m_top", [("segregation", 0.0), ("coupled", 0.0), ("coupled", 0.3)])
def test_mms_box_species_q1(scene, m_top, record_property):
    """numerics.species_scheme = box (fem/box.py), h free in the coupled scene, with the physical
    free surface m(1) = 0 (where the logit Galerkin f does not converge, see the xfail below).

    u, m, h keep orders 2 / 1. f: the nodes below the surface converge at 2 (max nodal error
    1.7e-3, 5.0e-4, 1.5e-4 on 16x8 .. 64x32), the surface node at ~1 (1.25e-2, 6.8e-3, 3.6e-3; it
    depends on dx as much as on dxi: in its row the x-transport has the weight dxi/2 against
    O(1/dxi) fluxes), which over a top cell of width dxi is L2 order 1.5 and H1 order 0.5.
    Measured (not theory): f_L2 1.58-1.64 (segregation), 1.49-1.58 (coupled) on the last two
    refinements; asserted at 1.55 +- 0.15, and f_H1 at 0.5 +- 0.3 (it falls from 0.8 to 0.5)."""
    errs, orders = study(scene, Q1_MESHES, m_top=m_top, scheme="box")
    record_property("errors", errs)
    record_property("orders", {k: [round(float(o), 3) for o in v] for k, v in orders.items()})
    last = {k: v[1:] for k, v in orders.items()}  # the first refinement (8x4) is pre-asymptotic
    keys = {"f_L2": 1.55}
    if scene == "coupled":
        keys.update({"u_L2": 2.0, "u_H1": 1.0, "m_L2": 2.0, "h_L2": 2.0, "h_max": 2.0})
    for key, theory in keys.items():
        assert np.all(np.abs(last[key] - theory) <= TOL_ORDER), f"{key} orders {np.round(orders[key], 3)} vs {theory}"
    assert np.all(np.abs(last["f_H1"] - 0.5) <= 0.3), orders["f_H1"]
    assert errs[-1]["f_L2"] < 4e-3


@pytest.mark.parametrize("scene", ["flow", "coupled"])
def test_mms_conservative_transport_q1(scene, record_property):
    """model.transport = conservative: the W field of continuity, W u_xi in the momentum, the species
    equation in divergence form (x-term by parts with the column rule), h from the volume flux.

    The manufactured flow has a constant volume flux (W(1) = 0, the kinematic condition). u, h, m
    keep orders 2 / 1. W = -int_0^xi (h u_h)_x carries the x-derivative of the Galerkin u_h, whose
    error is not smooth in x (no x-diffusion): W converges at 1.5 in L2 (measured 1.49-1.53, the
    same with Gauss or Gauss-Lobatto x-rules), and f, transported by W, inherits L2 order 1.5
    (H1 0.5). These are asserted as the measured rates of this formulation, not as theory."""
    errs, orders = study(scene, Q1_MESHES, m_top=0.3 if scene == "coupled" else 0.0, transport="conservative")
    record_property("errors", errs)
    keys = {"u_L2": 2.0, "u_H1": 1.0, "h_L2": 2.0, "om_L2": 1.5}
    if scene == "coupled":
        keys.update({"f_L2": 1.45, "m_L2": 2.0})
    check_orders(orders, keys, record_property, "orders")


@pytest.mark.xfail(strict=True, reason=(
    "known discretisation defect: with m = 0 at the free surface the discrete S = |gd_h|/(mu P_h) is "
    "unbounded in the top cell (Q1: u_h,xi is constant across the cell while P_h -> 0 linearly), "
    "even though the manufactured S is bounded; f does not converge there (orders ~2, 0.3, 0)"))
def test_mms_coupled_h_free_q1_free_surface():
    _, orders = study("coupled", [(8, 4), (16, 8), (32, 16)], m_top=0.0)
    assert np.all(np.abs(orders["f_L2"] - 2.0) <= TOL_ORDER)


@pytest.mark.xfail(strict=True, reason=(
    "model property, not a coding error: where the layer thickens (h' > 0) the mapped transport "
    "velocity (h u, -xi h' u) enters the domain through xi = 1, where D = b|gd| -> 0; the free "
    "surface is then an inflow boundary carrying only the natural zero-flux condition and the "
    "Galerkin f converges far below order 2 on 8x4 .. 64x32 (L2 orders 0.36, 0.12, 0.38)"))
def test_mms_segregation_thickening_layer_q1():
    _, orders = study("segregation", Q1_MESHES, thickening=True)
    assert np.all(np.abs(orders["f_L2"] - 2.0) <= TOL_ORDER)


@pytest.mark.parametrize("scene,m_top,keys", [
    ("flow", 0.0, {"u_L2": 2.0, "u_H1": 1.0, "h_L2": 2.0}),
    ("coupled", 0.3, {"u_L2": 2.0, "u_H1": 1.0, "f_L2": 2.0, "f_H1": 1.0, "h_L2": 2.0}),
])
def test_mms_supg_q1(scene, m_top, keys, record_property):
    """numerics.supg: the stabilised forms are consistent, so the orders are unchanged."""
    errs, orders = study(scene, Q1_MESHES, m_top=m_top, supg=True)
    record_property("errors", errs)
    check_orders(orders, keys, record_property, "orders")


def test_mesh_reference_axes_align_with_x_and_xi():
    """forms.column_rule (Gauss-Lobatto in reference x) and the SUPG cell sizes (J[0,0], J[1,1])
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
def test_mms_q2_cross_stream_order_three(scene, keys, record_property):
    """Q2, meshes 64x4 .. 512x32 (xi error dominant): least-squares orders L2 3, H1 2."""
    errs, orders = study(scene, Q2_XI_MESHES, degree=2)
    record_property("errors", errs)
    record_property("orders", {k: [round(float(o), 3) for o in v] for k, v in orders.items()})
    for key in keys:
        theory = 3.0 if key.endswith("L2") else 2.0
        assert abs(slope(errs, key) - theory) <= TOL_ORDER, (key, slope(errs, key), orders[key])


@pytest.mark.slow
def test_mms_q2_along_stream_order_two_galerkin_transport(record_property):
    """In x the equations are pure transport: even-degree Galerkin is second order in L2 (documented)."""
    errs, orders = study("momentum", Q2_X_MESHES, degree=2)
    record_property("errors", errs)
    check_orders(orders, {"u_L2": 2.0}, record_property, "orders")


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


@pytest.mark.parametrize("operator", ["momentum", "segregation"])
def test_weak_forms_are_the_mapped_physical_equations(operator, record_property):
    laws = load_case(None, []).laws()
    msh, _ = create_mesh(MeshSpec(L_MMS, 8, 4), MPI.COMM_SELF)
    x, xi = ufl.SpatialCoordinate(msh)

    def height(X):
        return 10.0 * (1.0 + 0.15 * ufl.cos(ufl.pi * X / L_MMS))

    # physical side: X, Y independent
    X = ufl.variable(x)
    Y = ufl.variable(xi * height(x))
    u, f, m = _physical_state(X, Y, height(X))
    P, rho = laws.K * laws.phi * m, laws.rho(f)
    gd = ufl.diff(u, Y)
    if operator == "momentum":
        flux = laws.shear_stress(gd, P, rho, ufl)
        R = laws.phi * rho * (u * ufl.diff(u, X) - laws.sin) - ufl.diff(flux, Y)
    else:
        flux = (laws.segregation_coefficient(gd, P, rho, ufl) * f * (1.0 - f)
                + laws.diffusivity(gd, ufl) * ufl.diff(f, Y))
        R = u * ufl.diff(f, X) - ufl.diff(flux, Y)
    # mapped side: the same functions of (x, xi); the forms take the derivatives
    h = height(x)
    um, fm, mm = _physical_state(x, xi * h, h)
    kw = dict(u=um, h=h, rho=laws.rho(fm), P=laws.K * laws.phi * mm, gd=um.dx(1) / h, xi=xi, f=fm,
              rho_stress=laws.rho(fm), mesh=msh)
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
    record_property("relative_mismatch", (float(rel), float(rel_mutant)))
    assert rel < 1e-9, rel
    assert rel_mutant > 1e-3, rel_mutant  # the check is able to fail
