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
def test_far_field_error_halves_at_second_order_in_nxi(method, figures):
    """The far field of a long chute, three species, conservative transport, against the exact fully
    developed state of the inlet fluxes, at nxi 25 and 50: the defects halve at order 2.

    Relative h and Delta y_com defects, then every species' y_com defect (d), at x = L; the FEM
    on 125 columns graded 10 along x. The defects are discretisation errors: pinned."""
    errs = {nxi: defects(method, nxi) for nxi in (25, 50)}
    for nxi, e in errs.items():
        figures.pin(f"h, Delta y_com (relative), y_com a, b, c [d] at nxi {nxi}", e)
    figures.order("their orders 25 -> 50", np.log2(np.abs(errs[25] / errs[50])), 2.0)


@pytest.mark.slow
def test_marching_order_in_nxi_ternary(figures):
    """The marching solver on the ternary (cases/ternary.yaml) converges at order 2 in nxi: outlet h, v_avg,
    Delta y_com and every species' y_com.

    Cells graded 30:1 to the surface, nxi = 25 .. 200, rtol 1e-8; successive differences of the
    outlet values. Asserted as the binary's (test_marching.py): the least-squares order of h and
    Delta y_com at 2 within 0.15, and every successive order of every quantity at least 2 - 0.15
    (v_avg and the heaviest species' y_com converge from above 2, as the binary's v_avg does)."""
    case = load_case(CASES / "ternary.yaml", ["numerics.surface_grading=30"])
    vals = []
    for n in (25, 50, 100, 200):
        _, _, c = march_profiles(case, n=n, rtol=1e-8)
        vals.append([c.h[-1], c.v_avg[-1], c.dycom[-1], *(y[-1] for y in c.ycom)])
    d = np.abs(np.diff(np.array(vals), axis=0))
    successive = np.log2(d[:-1] / d[1:])
    fit = -np.polyfit(np.arange(d.shape[0]), np.log2(d), 1)[0]
    figures.order("least-squares order of h, Delta y_com", fit[[0, 2]], 2.0)
    names = ("h", "v_avg", "Delta y_com", "y_com glass", "y_com alumina", "y_com steel")
    for k, name in enumerate(names):
        figures.above(f"{name}: successive orders 25-50-100-200", successive[:, k], 2.0 - 0.15)
