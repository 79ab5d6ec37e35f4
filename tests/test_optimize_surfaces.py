"""Surface.implicit_expr (CasADi) against implicit_value, and the smooth surrogate used by the optimiser."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hand_models import Egg, Ellipsoid, Sphere

SURFACES = [Egg(), Sphere(0.8), Ellipsoid(1.0, 0.7, 1.3)]
IDS = ["egg", "sphere", "ellipsoid"]


def _functions(surf):
    p = ca.SX.sym("p", 3)
    exact = ca.Function("f", [p], [surf.implicit_expr(p)])
    smooth = surf.implicit_expr(p, smooth=True)
    return exact, ca.Function("s", [p], [smooth]), ca.Function("g", [p], [ca.gradient(smooth, p)])


def _points(rng, n=3000):
    """Random points in a box around the objects, plus points on the z axis and at pole heights."""
    pts = rng.uniform(-2.2, 2.2, size=(n, 3))
    axis = np.column_stack([np.zeros(50), np.zeros(50), np.linspace(-2.2, 2.2, 50)])
    poles = np.array([[0.0, 0.0, math.pi / 2], [0.0, 0.0, -math.pi / 2], [0.3, 0.0, math.pi / 2]])
    return np.vstack([pts, axis, poles])


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
def test_exact_expression_equals_implicit_value(surf, rng):
    exact, _, _ = _functions(surf)
    pts = _points(rng)
    got = np.array([float(exact(x)) for x in pts])
    # same formula in CasADi and NumPy: equal to round-off (values are O(1))
    np.testing.assert_allclose(got, surf.implicit_value(pts), rtol=0, atol=1e-13)


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
def test_smooth_surrogate_has_the_same_sign_and_zero_set(surf, rng):
    _, smooth, grad = _functions(surf)
    pts = _points(rng)
    ref = surf.implicit_value(pts)
    got = np.array([float(smooth(x)) for x in pts])
    far = np.abs(ref) > 1e-9  # the sign is compared away from the surface itself
    assert np.all(np.sign(got[far]) == np.sign(ref[far]))
    # zero on the surface (points of the parametrisation), 1e-12: round-off of c(u, v)
    uu, vv = rng.uniform(-1.5, 1.5, 300), rng.uniform(-math.pi, math.pi, 300)
    on = surf.point(uu, vv)
    assert max(abs(float(smooth(x))) for x in on) < 1e-12
    # smooth: finite gradient everywhere, including the z axis and the pole heights
    assert np.all(np.isfinite(np.array([np.array(grad(x)).ravel() for x in pts])))


def test_egg_smooth_surrogate_is_first_order_exact_near_the_equator():
    """G/2 = (r - rho)(r + rho)/2 ~ (r - rho) where rho ~ 1 (u ~ 0): the ratio tends to rho(0) = 1."""
    egg = Egg()
    _, smooth, _ = _functions(egg)
    for d in (1e-2, 1e-3, 1e-4):
        p = np.array([1.0 + d, 0.0, 0.0])
        assert float(smooth(p)) / egg.implicit_value(p) == pytest.approx(1.0, abs=2 * d)


def test_egg_smooth_surrogate_is_c1_across_the_poles():
    """dG/dz is continuous at z = +-pi/2 (the clip of asin leaves no kink): one-sided slopes agree."""
    egg = Egg()
    _, _, grad = _functions(egg)
    for z0 in (math.pi / 2, -math.pi / 2):
        below = np.array(grad([0.2, 0.1, z0 - 1e-7 * np.sign(z0)])).ravel()[2]
        above = np.array(grad([0.2, 0.1, z0 + 1e-7 * np.sign(z0)])).ravel()[2]
        # |s| = 1 -/+ 6e-8: the slopes differ by O(sqrt(1 - s^2)) ~ 3e-4 on the inner side
        assert below == pytest.approx(above, abs=1e-3)
