"""Surfaces: eq. (1) egg, sphere, ellipsoid — derivatives, normals, projection, mesh."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import central_difference
from hand_models import Egg, Ellipsoid, Sphere, surface_from_dict
from stratopt.errors import InvalidInputError, SurfaceSingularityError

SURFACES = [Egg(), Sphere(0.8), Ellipsoid(1.0, 0.7, 1.3)]
IDS = ["egg", "sphere", "ellipsoid"]
FD_TOL = 1e-8  # central differences, h = 1e-6 (see test_paper_hand)
# away from the poles: |u| <= pi/2 - 0.05 keeps |c_u x c_v| >= ~0.05, so Newton is well conditioned
U_SAFE = math.pi / 2 - 0.05


def test_egg_formula_eq1():
    e = Egg()
    u, v = 0.4, -2.1
    rho = (1 + u / math.pi) * math.cos(u)
    np.testing.assert_allclose(e.point(u, v), [rho * math.cos(v), rho * math.sin(v), math.pi / 2 * math.sin(u)], atol=1e-15)


def test_egg_cu_cross_cv_points_inward(rng):
    """Fact of the issue: for the egg, c_u x c_v points *into* the object."""
    e = Egg()
    for _ in range(200):
        u, v = rng.uniform(-U_SAFE, U_SAFE), rng.uniform(-math.pi, math.pi)
        c, cu, cv, n = e.frame(u, v)
        inward = np.cross(cu, cv)
        inward /= np.linalg.norm(inward)
        assert e.is_inside(c + 1e-4 * inward)
        assert not e.is_inside(c - 1e-4 * inward)
        np.testing.assert_allclose(n, -inward, atol=1e-14)


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
def test_normal_is_outward_unit_and_orthogonal(surf, rng):
    for _ in range(100):
        u, v = rng.uniform(-U_SAFE, U_SAFE), rng.uniform(-math.pi, math.pi)
        c, cu, cv, n = surf.frame(u, v)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-14)
        assert abs(n @ cu) < 1e-13 and abs(n @ cv) < 1e-13
        assert not surf.is_inside(c + 1e-4 * n) and surf.is_inside(c - 1e-4 * n)
        assert abs(surf.implicit_value(c)) < 1e-12


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
def test_partials_and_offset_jacobian_vs_finite_differences(surf, rng):
    for _ in range(30):
        uvz = np.array([rng.uniform(-U_SAFE, U_SAFE), rng.uniform(-math.pi, math.pi), rng.uniform(-0.3, 0.5)])
        cu, cv = surf.partials(uvz[0], uvz[1])
        fd = central_difference(lambda x: surf.point(x[0], x[1]), uvz[:2])
        np.testing.assert_allclose(np.column_stack([cu, cv]), fd, atol=FD_TOL)
        np.testing.assert_allclose(surf.offset_jacobian(uvz), central_difference(surf.offset_point, uvz), atol=FD_TOL)


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
@settings(max_examples=150, deadline=None)
@given(
    u=st.floats(-U_SAFE, U_SAFE),
    v=st.floats(-math.pi + 1e-9, math.pi),
    z=st.floats(-0.2, 1.0),
)
def test_projection_round_trip(surf, u, v, z):
    """offset_point then project returns (u, v, z) to 1e-10 away from the poles."""
    p = surf.offset_point([u, v, z])
    back = surf.project(p, guess=[u + 0.02, v - 0.02, z + 0.01])
    assert abs(back[0] - u) < 1e-10 and abs(back[2] - z) < 1e-10
    assert abs(math.remainder(back[1] - v, 2 * math.pi)) < 1e-10
    # and from the unguided start (nearest grid vertex) for points near the surface
    if abs(z) < 0.15:
        free = surf.project(p)
        assert np.linalg.norm(surf.offset_point(free) - p) < 1e-10


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
def test_poles_raise_clear_error_not_nan(surf):
    for u in (math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-9):
        with pytest.raises(SurfaceSingularityError, match="pole"):
            surf.normal(u, 0.3)
        with pytest.raises(SurfaceSingularityError, match="pole"):
            surf.offset_point([u, 0.3, 0.1])
    # projecting a point on the axis above the north pole lands on the pole
    top = surf.point(math.pi / 2, 0.0) + np.array([0.0, 0.0, 0.3])
    with pytest.raises(SurfaceSingularityError):
        surf.project(top)


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
def test_mesh_closed_and_outward(surf):
    mesh = surf.mesh(24, 48)
    edges = {}
    for f in mesh.faces:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            edges[(a, b)] = edges.get((a, b), 0) + 1
    # closed, consistently oriented 2-manifold: every directed edge once, its reverse once
    assert all(c == 1 for c in edges.values())
    assert all((b, a) in edges for (a, b) in edges)
    v = mesh.vertices[mesh.faces]
    volume = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0
    assert volume > 0
    assert np.all(np.abs(surf.implicit_value(mesh.vertices)) < 1e-9)


def test_sphere_mesh_volume_converges():
    s = Sphere(1.0)
    exact = 4 / 3 * math.pi
    errs = []
    for n in (16, 32, 64):
        m = s.mesh(n, 2 * n)
        v = m.vertices[m.faces]
        errs.append(abs(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0 - exact))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 5e-3


def test_egg_inside_outside_simple_points():
    e = Egg()
    assert e.is_inside([0, 0, 0]) and e.is_inside([0.9, 0, 0]) and not e.is_inside([1.1, 0, 0])
    assert e.is_inside([0, 0, 1.5]) and not e.is_inside([0, 0, 1.6])
    assert not e.is_inside([1, 1, 0])  # finger 1's base is outside the unrotated egg


@pytest.mark.parametrize("surf", SURFACES, ids=IDS)
def test_dict_round_trip(surf):
    again = surface_from_dict(surf.to_dict())
    assert again == surf and type(again) is type(surf)


def test_bad_surface_input():
    with pytest.raises(InvalidInputError, match="radius"):
        Sphere(-1.0)
    with pytest.raises(InvalidInputError, match="semi-axes"):
        Ellipsoid(1.0, float("nan"), 1.0)
    with pytest.raises(InvalidInputError, match="unknown surface kind"):
        surface_from_dict({"kind": "torus"})
    with pytest.raises(InvalidInputError, match="finite"):
        Egg().point(float("nan"), 0.0)
    with pytest.raises(InvalidInputError, match="size 3"):
        Egg().offset_point([0.1, 0.2])
