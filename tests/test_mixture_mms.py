r"""Method of manufactured solutions for a mixture of three species (the FEM box scheme, fem/box.py).

Weak MMS as in test_fem_mms.py: the discrete problem solved is F(w; v) - F(w_e; v) = 0 with F the
package's own forms and w_e the manufactured state (UFL expressions of x, xi), so the errors measure
the discretisation. Three species of density ratios 1 (the reference, the remainder), 1.6 and 3.1;
the solved fractions

    f_2 = 0.30 + 0.10 sin(s + 1/2) cos(pi xi),   f_3 = 0.25 + 0.10 cos(s) cos(pi xi + 0.4),

s = pi x / L, so f_1 = 1 - f_2 - f_3 in [0.25, 0.65]; u, h, m (and W) are test_fem_mms.manufactured's.

Every scheme a case with more than two species can select (schema: the box scheme with f itself the
unknown) is checked at its order, meshes halving both cell sizes:

* species_x galerkin (central in x), paper transport: second order, nodes and L2 2, H1 1;
* species_x euler (backward Euler in x, the default), paper transport: first order (the x error);
* the conservative transport (its control-volume form, euler): first order.

At theory with the regular surface trace f(1) = f_N (monkeypatched, the outflow of a surface where S
is bounded, as every manufactured surface here): the packed-top closure of the paper's surface
(closures.surface_traces) is built for an infinite S at the surface and is first order at the surface
nodes of a manufactured one (the binary's documented defect, test_fem_mms.py), which the galerkin case
shows, the nodes below the surface staying at order 2.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI
from test_fem_mms import L_MMS, manufactured

from chutefem.fem import box, forms
from chutefem.fem.columns import Reduction
from chutefem.fem.discretisation import Discretisation
from chutefem.fem.mesh import TAGS, MeshSpec, create_mesh
from chutefem.fem.newton import NewtonSolver
from chutefem.fem.problem import ReducedProblem
from chutefem.loading import load_case
from chutefem.model.mixture import density_groups

RATIOS = (1.6, 3.1)
GROUPS = density_groups((1.0, *RATIOS))
SPECIES = ("f", "f2")


def fractions(msh):
    x, xi = ufl.SpatialCoordinate(msh)
    s = ufl.pi * x / L_MMS
    return (0.30 + 0.10 * ufl.sin(s + 0.5) * ufl.cos(ufl.pi * xi),
            0.25 + 0.10 * ufl.cos(s) * ufl.cos(ufl.pi * xi + 0.4))


def exact_fields(ex, f, laws, msh, scene: str, transport: str) -> forms.Fields:
    """The Fields of the manufactured state (a segregation scene: m from the exact P, as forms.residual)."""
    rho = laws.rho(f)
    cons = dict(om=ex["om"], om_faces=ex["omf"], conservative=True) if transport == "conservative" else {}
    return forms.Fields(u=ex["u"], h=ex["h"], rho=rho, P=laws.pressure(ex["h"] * ex["m"]), gd=ex["u"].dx(1) / ex["h"],
                        xi=ex["xi"], f=f, m=ex["m"], rho_stress=rho, mesh=msh, **cons)


def residuals(scene, w, laws, disc, tags, msh, ex, fe):
    """(F(w), F(w_e)) of the scene: the species equations alone on the exact u, h, m (segregation), or
    the package's whole coupled residual with h free."""
    V = w.function_space
    t = ufl.TestFunction(V)
    ds_top = forms.surface_measure(msh, tags, TAGS["surface"])
    if scene == "segregation":
        tests = (t[0], t[1])
        fw = forms.Fields(u=ex["u"], h=ex["h"], rho=laws.rho((w[0], w[1])), P=fe.P, gd=fe.gd, xi=ex["xi"],
                          f=(w[0], w[1]), m=ex["m"], rho_stress=laws.rho((w[0], w[1])), mesh=msh)
        return (box.species(fw, tests, laws, msh, ds_top, disc.species_x, GROUPS),
                box.species(fe, tests, laws, msh, ds_top, disc.species_x, GROUPS))
    comps = disc.components
    F = forms.residual(w, laws, 1.0, disc, tags, groups=GROUPS)
    dx = forms.volume_measure(msh, disc)
    dxq, dxq_f = forms.column_measures(msh, disc)
    tests = tuple(t[comps.index(n)] for n in SPECIES)
    Fe = forms.momentum(fe, t[0], laws, dx) + forms.overburden(fe, t[comps.index("m")], dx)
    if disc.conservative:
        Fe += box.conservative_species(fe, tests, laws, msh) + forms.continuity(fe, t[comps.index("om")], dx)
        Fe += box.continuity(fe, t[comps.index("omf")], msh)
    else:
        Fe += box.species(fe, tests, laws, msh, ds_top, disc.species_x, GROUPS)
    return F, Fe + forms.flux_constraint(fe, t[len(comps) - 1], laws, 1.0, dxq, dxq_f)


def mms3(scene: str, nx: int, nxi: int, x_scheme: str = "galerkin", transport: str = "paper",
         m_top: float = 0.3) -> dict:
    laws = load_case(None, []).laws()
    laws = forms.with_parameters(laws, ratios=RATIOS)
    disc = Discretisation("coupled", transport, "box", 1, False, x_scheme, "f", n_species=2)
    msh, tags = create_mesh(MeshSpec(L_MMS, nx, nxi), MPI.COMM_SELF)
    ex = manufactured(msh, m_top, kinematic=transport == "conservative")
    f = fractions(msh)
    ex.update(dict(zip(SPECIES, f)))
    comps = SPECIES if scene == "segregation" else disc.components
    V = fem.functionspace(msh, ("Lagrange", 1, (len(comps),)))
    w = fem.Function(V)
    fe = exact_fields(ex, f, laws, msh, scene, transport)
    F, Fe = residuals(scene, w, laws, disc, tags, msh, ex, fe)
    red = Reduction(V, has_h="h" in comps)
    xr, idx, val = _start(red, w, V, ex, comps)
    newton = NewtonSolver(ReducedProblem(w, F - Fe, red, idx, val),
                          options={"snes_rtol": 1e-11, "snes_atol": 1e-12, "snes_max_it": 20},
                          prefix=f"mms3_{scene}_{transport}_{x_scheme}_{nx}x{nxi}_")
    its, reason = newton.solve(xr)
    assert reason > 0, f"MMS Newton failed ({scene}, {nx}x{nxi}): reason {reason}"
    return _errors(msh, w, ex, comps, red, newton)


def _start(red, w, V, ex, comps):
    """The nodal interpolant of the exact state, 3 % (1 % in h) off inside, and the Dirichlet rows:
    u at the inlet and the base, the fractions at the inlet, m at the surface, W at the base, h(0)."""
    w.interpolate(fem.Expression(ufl.as_vector([ex[c] for c in comps]), V.element.interpolation_points))
    bs = red.bs
    nodal = w.x.array[: red.n_own * bs].reshape(-1, bs).copy()
    xr = red.create_reduced_vector()
    a = xr.getArray()
    a[: red.nnon].reshape(-1, bs - red.nh)[:] = nodal[:, : bs - red.nh]
    if red.has_h:
        a[red.nnon:] = np.array([nodal[red.col_of_node == j, bs - 1].mean() for j in range(red.ncol)])[
            red.cstart:red.cend]
    X = red.coords_own
    inlet, base = np.flatnonzero(np.abs(X[:, 0]) < 1e-10), np.flatnonzero(np.abs(X[:, 1]) < 1e-10)
    surf = np.flatnonzero(np.abs(X[:, 1] - 1.0) < 1e-10)
    rows = {"u": np.union1d(inlet, base), "f": inlet, "f2": inlet, "m": surf, "om": base}
    idx = [i for c, nodes in rows.items() if c in comps for i in red.red_local(nodes, comps.index(c))]
    if red.has_h:
        idx += list(red.h_local([0]))
    idx = np.array(idx, dtype=np.int32)
    val = a[idx].copy()
    a[: red.nnon] *= 1.03
    if red.has_h:
        a[red.nnon:] *= 1.01
    del a
    return xr, idx, val


def _errors(msh, w, ex, comps, red, newton) -> dict:
    dxe = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 8})
    norm = lambda e: float(np.sqrt(fem.assemble_scalar(fem.form(ufl.inner(e, e) * dxe))))
    part = lambda c: w[comps.index(c)]
    V1 = fem.functionspace(msh, ("Lagrange", 1))
    X = V1.tabulate_dof_coordinates()
    free, top = np.abs(X[:, 0]) > 1e-10, np.abs(X[:, 1] - 1.0) < 1e-10
    out = {}
    for c in SPECIES:
        out[f"{c}_L2"], out[f"{c}_H1"] = norm(part(c) - ex[c]), norm(ufl.grad(part(c) - ex[c]))
        vals = []
        for expr in (part(c), ex[c]):
            fn = fem.Function(V1)
            fn.interpolate(fem.Expression(expr, V1.element.interpolation_points))
            vals.append(fn.x.array)
        err = np.abs(vals[0] - vals[1])
        out[f"{c}_node_below"], out[f"{c}_node_surface"] = float(err[free & ~top].max()), float(err[free & top].max())
    out["rest_L2"] = norm((1.0 - part("f") - part("f2")) - (1.0 - ex["f"] - ex["f2"]))
    for c in ("u", "m"):
        if c in comps:
            out[f"{c}_L2"] = norm(part(c) - ex[c])
    if "h" in comps:
        s = np.pi * red.xcol / L_MMS
        out["h_max"] = float(np.max(np.abs(red.gather_columns(newton.x) - 10.0 * (1.0 + 0.15 * np.cos(s)))))
    return out


def study(scene, meshes, **kw):
    errs = [mms3(scene, nx, nxi, **kw) for nx, nxi in meshes]
    return errs, {k: np.log2(np.array([e[k] for e in errs[:-1]]) / np.array([e[k] for e in errs[1:]]))
                  for k in errs[0]}


def check(figures, errs, orders, expected, start=0):
    """Each key's observed orders (from refinement ``start`` on) at ``expected`` within 0.15, and
    its errors on every mesh pinned (the figures of docs/results/verification_mixtures.md)."""
    for key, theory in expected.items():
        figures.pin(f"{key} errors", [e[key] for e in errs])
        figures.order(f"{key} orders" + (f" from refinement {start + 1}" if start else ""), orders[key][start:], theory)


MESHES = [(8, 4), (16, 8), (32, 16), (64, 32)]
COUPLED_MESHES = [(16, 8), (32, 16), (64, 32)]


@pytest.fixture
def regular_trace(monkeypatch):
    monkeypatch.setattr(box, "surface_traces", lambda f_top, groups: tuple(f_top))


def test_mms3_box_galerkin_x_second_order(regular_trace, figures):
    """species_x galerkin, the species equations on a prescribed flow: every species at order 2 below the
    surface and in L2, 1 in H1, the reference (the remainder) at 2 too; the surface nodes approach 2 from
    below as the binary's do (asserted rising, the last above 1.7)."""
    errs, orders = study("segregation", MESHES, x_scheme="galerkin")
    keys = (("L2", 2.0), ("H1", 1.0), ("node_below", 2.0))
    check(figures, errs, orders, {**{f"{c}_{k}": o for c in SPECIES for k, o in keys}, "rest_L2": 2.0}, start=1)
    for c in SPECIES:
        surface = orders[f"{c}_node_surface"]
        figures.pin(f"{c}_node_surface errors", [e[f"{c}_node_surface"] for e in errs])
        figures.note(f"{c}_node_surface orders", surface, "rising towards 2 (asserted: rising, the last above 1.7)")
        assert np.all(np.diff(surface) > 0) and surface[-1] > 1.7, (c, surface)


def test_mms3_box_galerkin_x_packed_top_closure(figures):
    """The same with the paper's packed-top closure: the nodes below the surface at order 2, the surface
    nodes first order (the closure's documented defect at a surface where S is bounded)."""
    errs, orders = study("segregation", MESHES, x_scheme="galerkin")
    check(figures, errs, orders, {f"{c}_node_below": 2.0 for c in SPECIES}, start=1)
    for c in SPECIES:  # the closure's defect: first order, its size pinned
        figures.pin(f"{c}_node_surface errors", [e[f"{c}_node_surface"] for e in errs])
        figures.order(f"{c}_node_surface order on the last refinement", orders[f"{c}_node_surface"][-1:], 1.0)


def test_mms3_coupled_galerkin_x_h_free(regular_trace, figures):
    """The whole coupled residual (momentum, three species, overburden, flux constraint, h free) with
    species_x galerkin: f, u, m, h at order 2."""
    errs, orders = study("coupled", COUPLED_MESHES, x_scheme="galerkin")
    check(figures, errs, orders, {"f_L2": 2.0, "f2_L2": 2.0, "u_L2": 2.0, "m_L2": 2.0, "h_max": 2.0})


def test_mms3_coupled_euler_first_order(regular_trace, figures):
    """species_x euler (the default): backward Euler in x, first order (x and xi halved together),
    approached from below as the binary's: asserted from the second refinement."""
    errs, orders = study("coupled", COUPLED_MESHES, x_scheme="euler")
    check(figures, errs, orders,
          {"f_L2": 1.0, "f2_L2": 1.0, "f_node_below": 1.0, "f2_node_below": 1.0, "f_node_surface": 1.0}, start=1)


def test_mms3_conservative_first_order(figures):
    """model.transport conservative (its control volumes, backward Euler in x, face velocities omf), on
    16x8 .. 128x64 as the binary's: u, m, f at order 1 below the surface from the second refinement on
    (u on the last). The surface nodes do not converge on these meshes, as the binary's do not
    (test_fem_mms.py::test_mms_conservative_box_q1): their errors are pinned, the defect's size."""
    errs, orders = study("coupled", COUPLED_MESHES + [(128, 64)], x_scheme="euler", transport="conservative")
    check(figures, errs, orders, {"f_L2": 1.0, "f2_node_below": 1.0, "m_L2": 1.0}, start=1)
    figures.pin("u_L2 errors", [e["u_L2"] for e in errs])
    figures.order("u_L2 order on the last refinement", orders["u_L2"][-1:], 1.0)
    for c in SPECIES:  # the defect: bounded, not converging on these meshes; its size pinned
        figures.pin(f"{c}_node_surface errors", [e[f"{c}_node_surface"] for e in errs])
