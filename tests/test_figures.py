"""Figures (stratopt.viz.figures): analogs of Figs. 8, 11, 12 written as PNG, atomically, not blank."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.image import imread
from plan_factory import _rot
from test_checks import clear_plan

from stratopt.errors import InvalidInputError
from stratopt.manipulation.allegro import plan_allegro_reorientation
from stratopt.viz.contacts import contact_points
from stratopt.viz.figures import (
    FIGURE_NAMES,
    contact_points_object,
    figure_contacts_3d,
    figure_joint_angles,
    figure_orientation_and_fitted,
    orientation_angles,
    write_figures,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_real_png(path, min_size=(600, 600)):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000
    img = imread(path)[..., :3]
    h, w = img.shape[:2]
    assert h >= min_size[0] and w >= min_size[1]
    # not blank: a white canvas has std 0; the plots' lines, shading and labels give ~0.1
    assert img.std() > 0.05
    # and ink is not a few stray pixels: more than 2 % of the pixels are not white
    assert np.mean(img.min(axis=2) < 0.9) > 0.02


def test_write_figures(tmp_path):
    paths = write_figures(clear_plan(), tmp_path)
    assert [p.name for p in paths] == [FIGURE_NAMES["fig11"], FIGURE_NAMES["fig12"].format(finger=1),
                                       FIGURE_NAMES["fig08"]]
    for p in paths:
        assert_real_png(p)
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted(p.name for p in paths)  # no temp files left


def test_each_figure_function(tmp_path):
    plan = clear_plan()
    assert figure_orientation_and_fitted(plan, tmp_path / "a.png", finger=2).name == "a.png"
    assert figure_joint_angles(plan, tmp_path / "b.png", finger=4).name == "b.png"
    assert figure_contacts_3d(plan, tmp_path / "c.png").name == "c.png"
    for name in ("a.png", "b.png", "c.png"):
        assert_real_png(tmp_path / name)


def test_orientation_angles_sum_the_palm_frame_rotation():
    """A rotation about a fixed axis: the running sum of the increments' rotation vectors is the
    rotation vector of the total (6 deg about [1, 1, 1] / sqrt 3), to round-off."""
    plan = clear_plan()
    phi = orientation_angles(plan)
    assert phi.shape == (plan.n_samples, 3) and np.all(phi[0] == 0)
    expected = math.radians(6) * np.ones(3) / math.sqrt(3)
    np.testing.assert_allclose(phi[30], expected, atol=1e-13)
    np.testing.assert_allclose(phi[-1], expected, atol=1e-13)  # the object stands still while finger 1 moves
    R = np.array([_rot((1, 0, 0), 0.3 * k / 10) for k in range(11)])
    p2 = plan.with_(times=plan.times[:11], q=plan.q[:11], object_position=plan.object_position[:11], object_rotation=R,
                    in_contact=plan.in_contact[:11], fitted=plan.fitted[:11], fingertips_palm=plan.fingertips_palm[:11],
                    active_input=plan.active_input[:11], stratum=plan.stratum[:11])
    np.testing.assert_allclose(orientation_angles(p2)[-1], [0.3, 0, 0], atol=1e-14)


def to_object_frame(plan, x):
    return np.einsum("tji,tfj->tfi", plan.object_rotation, x - plan.object_position[:, None, :])


def test_contact_points_of_fingertip_spheres_are_on_the_object(tmp_path):
    """Fig. 8 of an Allegro plan (fingertip spheres of radius rho): the points drawn are each
    sphere's point nearest the object, on the surface in contact, rho from the fingertip frame."""
    plan = plan_allegro_reorientation(angle_deg=10.0)
    rho = plan.tip_radius
    assert rho > 0 and plan.in_contact.any() and not plan.in_contact.all()
    pts = contact_points_object(plan)
    assert pts.shape == plan.fingertips_palm.shape
    r = plan.surface_object().radius  # the object frame's origin is the sphere's centre
    assert np.abs(np.linalg.norm(pts, axis=-1) - r)[plan.in_contact].max() < 1e-9
    tips = to_object_frame(plan, plan.fingertips_palm)
    assert np.abs(np.linalg.norm(pts - tips, axis=-1) - rho).max() < 1e-9
    np.testing.assert_allclose(pts, to_object_frame(plan, contact_points(plan)), rtol=0, atol=1e-15)
    assert_real_png(figure_contacts_3d(plan, tmp_path / "c.png"))


def test_contact_points_of_point_fingertips_are_the_fingertips():
    plan = clear_plan()
    assert plan.tip_radius == 0
    np.testing.assert_allclose(contact_points_object(plan), to_object_frame(plan, plan.fingertips_palm),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(contact_points(plan), plan.fingertips_palm, rtol=0, atol=1e-9)


def test_bad_requests(tmp_path):
    plan = clear_plan()
    with pytest.raises(InvalidInputError, match="does not exist"):
        write_figures(plan, tmp_path / "nope")
    with pytest.raises(InvalidInputError, match="allowed 1..4"):
        write_figures(plan, tmp_path, finger=5)
    with pytest.raises(InvalidInputError, match="allowed 1..4"):
        figure_joint_angles(plan, tmp_path / "x.png", finger=0)
    with pytest.raises(InvalidInputError, match="directory"):
        figure_contacts_3d(plan, tmp_path / "missing" / "x.png")
    assert list(tmp_path.iterdir()) == []  # nothing written by a refused request
