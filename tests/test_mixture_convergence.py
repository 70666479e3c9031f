"""Convergence of three species: the far field of a long chute against the exact fully developed state
(model/limits.mixture_state, what `chutefem limit` writes) in both solvers, and the marching solver's
order in nxi on the developing ternary.

The conservative transport conserves every species' flux, so the far field is exactly the fully
developed state of the inlet fluxes: what remains at x = L is the discretisation's error across the
layer (the x-derivatives vanish there), which halves at the solvers' order in nxi, 2 for both.
Densities 1, 2, 3, 29 deg, c = 1 (segregation three times faster than at c = 3, so that L = 20000
saturates: h at 0.8 L and at L agree to 4e-8 relative), cells graded 10 to the surface.
"""

import numpy as np
import pytest
from conftest import CASES, march_profiles

from chutefem.case_model import build_model
from chutefem.loading import load_case
from chutefem.model.limits import fully_developed
from chutefem.runs.dispatch import quiet, solve

FAR = ["material.species=[{name: a, density: 1.0}, {name: b, density: 2.0}, {name: c, density: 3.0}]",
       "inlet.concentration.values={a: 0.4, b: 0.3, c: 0.3}", "chute.theta_deg=29", "material.c=1.0",
       "model.transport=conservative", "chute.length=20000", "numerics.surface_grading=10",
       "numerics.cross_check=false"]
# measured (the FEM on 125 columns graded 10 along x): relative h and Delta y_com defects, then every
# species' y_com defect (d), at x = L
MEASURED = {"fem": {25: [6.918e-4, 1.943e-3, 1.705e-2, 2.645e-2, -4.409e-3],
                    50: [1.712e-4, 4.793e-4, 4.210e-3, 6.433e-3, -1.084e-3]},
            "marching": {25: [-4.500e-4, -1.017e-3, -1.459e-2, -2.567e-2, -3.363e-3],
                         50: [-1.092e-4, -2.490e-4, -3.570e-3, -6.241e-3, -8.194e-4]}}


def defects(method: str, nxi: int) -> np.ndarray:
    case = load_case(None, [*FAR, f"numerics.nxi={nxi}"])
    exact = fully_developed(build_model(case))
    p = solve(case, method, log=quiet).profiles
    saturated = abs(np.interp(0.8 * case.chute.length, p.x, p.h) / p.h[-1] - 1.0)
    assert saturated < 1e-6, saturated  # the far field is reached inside the domain
    return np.array([p.h[-1] / exact.h_inf - 1.0, p.dycom[-1] / exact.dycom_inf - 1.0,
                     *(p.ycom[i][-1] - exact.ycom_inf[i] for i in range(3))])


@pytest.mark.slow
@pytest.mark.parametrize("method", ["fem", "marching"])
def test_far_field_error_halves_at_second_order_in_nxi(method, record_property):
    errs = {nxi: defects(method, nxi) for nxi in (25, 50)}
    record_property("defects", {n: [float(v) for v in e] for n, e in errs.items()})
    orders = np.log2(np.abs(errs[25] / errs[50]))
    record_property("orders", [round(float(o), 3) for o in orders])
    assert np.all(np.abs(orders - 2.0) <= 0.15), orders
    for nxi, stated in MEASURED[method].items():  # the figures quoted in docs/verification.md
        assert errs[nxi] == pytest.approx(np.array(stated), rel=0.02), (nxi, errs[nxi])


@pytest.mark.slow
def test_marching_order_in_nxi_ternary():
    """The marching solver on the ternary (cases/ternary.yaml), cells graded 30:1 to the surface, nxi = 25
    .. 200, rtol 1e-8: the outlet h, v_avg, Delta y_com and every species' y_com at order 2 (successive
    differences; measured 2.10, 2.00 (h); 2.16, 2.33 (v_avg); 2.16, 2.08 (Delta y_com); 2.16, 2.05 / 2.05,
    2.13 / 2.18, 2.13 (y_com glass / alumina / steel)). Asserted as the binary's (test_marching.py): the
    least-squares order of h and Delta y_com at 2 within 0.15, and every successive order of every
    quantity at least 2 - 0.15 (v_avg and the steel's y_com converge from above 2, least-squares 2.24
    and 2.15, as the binary's v_avg does)."""
    case = load_case(CASES / "ternary.yaml", ["numerics.surface_grading=30"])
    vals = []
    for n in (25, 50, 100, 200):
        _, _, c = march_profiles(case, n=n, rtol=1e-8)
        vals.append([c.h[-1], c.v_avg[-1], c.dycom[-1], *(y[-1] for y in c.ycom)])
    d = np.abs(np.diff(np.array(vals), axis=0))
    successive = np.log2(d[:-1] / d[1:])
    fit = -np.polyfit(np.arange(d.shape[0]), np.log2(d), 1)[0]
    assert np.all(np.abs(fit[[0, 2]] - 2.0) <= 0.15), (fit, successive)  # h, Delta y_com
    assert np.all(successive >= 2.0 - 0.15), (fit, successive)
