"""The constitutive laws: limits, symmetries and the numpy/UFL single source."""

import math

import numpy as np
import pytest
import ufl

from chutefem.loading import load_case
from chutefem.model.physics import expit, logit


@pytest.fixture
def laws():
    return load_case(None).laws()


def test_mu_inverse_round_trip(laws):
    rh = laws.rheology
    for mu in np.linspace(rh.mu_s + 1e-3, rh.mu_m - 1e-3, 7):
        assert rh.mu(rh.inverse(mu)) == pytest.approx(mu, rel=1e-13)


def test_friction_limits_and_inertial_number(laws):
    rh = laws.rheology
    gd, P, rho = 0.3, 2.0, 1.5
    I = laws.inertial_number(gd, P, rho)
    assert I == pytest.approx(math.hypot(gd, laws.delta) * math.sqrt(rho / P))
    assert laws.friction(gd, P, rho) == pytest.approx(rh.mu(I), rel=1e-14)
    # free surface: P -> 0 gives mu -> mu_m and tau -> 0 without dividing by zero
    assert laws.friction(gd, 0.0, rho) == pytest.approx(rh.mu_m)
    assert laws.shear_stress(gd, 0.0, rho) == 0.0


def test_stress_is_odd_and_smooth_through_zero_shear(laws):
    P, rho = 1.0, 1.0
    assert laws.shear_stress(-0.2, P, rho) == pytest.approx(-laws.shear_stress(0.2, P, rho))
    assert laws.shear_stress(0.0, P, rho) == 0.0
    # regularised yield: at |gd| >> delta the mu_s P plateau is recovered
    assert laws.shear_stress(1e-3, P, rho) == pytest.approx(laws.rheology.mu_s * P, rel=1e-2)


def test_segregation_over_diffusion_is_B_over_tau(laws):
    gd, P, rho = 0.4, 3.0, laws.rho([0.3])  # a binary at f = 0.3
    S = laws.segregation_coefficient(gd, P, rho, laws.r - 1.0)
    D = laws.diffusivity(gd)
    mu = laws.friction(gd, P, rho)
    B = laws.exclusion_B(laws.r - 1.0)
    assert S / D == pytest.approx(B / (mu * P), rel=1e-14)
    # = B / tau up to the shear-rate floor: tau carries gd/|gd|_r = 1 - O(delta^2/gd^2)
    assert S / D == pytest.approx(B / laws.shear_stress(gd, P, rho), rel=10 * (laws.delta / gd) ** 2)
    # its heavy species sinks at S (1 - f): S(r_H - rho) = S(r - 1) (1 - f)
    assert laws.segregation_velocity(laws.r, gd, P, rho) == pytest.approx(-S * 0.7, rel=1e-14)


def test_laws_build_ufl_expressions(laws):
    mesh_free = ufl.Coefficient(ufl.FunctionSpace(
        ufl.Mesh(__import__("basix.ufl").ufl.element("Lagrange", "quadrilateral", 1, shape=(2,))),
        __import__("basix.ufl").ufl.element("Lagrange", "quadrilateral", 1)))
    expr = laws.segregation_coefficient(mesh_free, 1.0 + mesh_free**2, laws.rho([expit(mesh_free, ufl)]), 1.0, ufl)
    assert isinstance(expr, ufl.core.expr.Expr)


def test_logit_expit_inverse():
    f = np.array([1e-12, 0.3, 0.5, 0.999])
    assert np.allclose(expit(logit(f)), f, rtol=1e-12)
    assert expit(np.array([-800.0]))[0] == 0.0  # no overflow warning path
