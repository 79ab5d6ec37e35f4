r"""Where the viewers draw a finger's contact: :func:`contact_points`.

A hand with fingertip spheres (``plan.tip_radius`` = :math:`\rho > 0`, e.g. the Allegro
hand) has its fingertip frame at the sphere's centre, :math:`\rho` away from the object,
so ``plan.fingertips_palm`` is not where the finger touches the object.  ``plan.fitted``
holds (u, v, z) with the centre at :math:`c(u,v) + (\rho + z)\,n(u,v)`; the point of
the fingertip nearest the object is therefore eq. (29) on the *physical* surface,
:math:`p_o + R\,(c(u,v) + z\,n(u,v))`: the contact point while in contact (z = 0), the
sphere's lowest point (z above the surface) while the finger relocates.  For point
fingertips (:math:`\rho = 0`, the paper's hand) that is the fingertip frame itself, and
``plan.fingertips_palm`` is returned unchanged.

This module imports only NumPy and the fitted-coordinate maps, so the matplotlib
figures and the meshcat scene can both use it without pulling in each other's backend.
"""

from __future__ import annotations

import numpy as np

from stratopt.kinematics.fitted_map import object2palm

__all__ = ["contact_points"]


def contact_points(plan) -> np.ndarray:
    r"""Palm-frame point of every fingertip nearest the object, shape (T, F, 3).

    ``plan.fingertips_palm`` itself when ``plan.tip_radius`` is 0 (point fingertips);
    otherwise :func:`~stratopt.kinematics.fitted_map.object2palm` of ``plan.fitted`` on
    the physical surface ``plan.surface_object()`` at every sample's object pose, which
    lies on the surface whenever the finger is in contact and ``tip_radius`` from the
    fingertip frame always.

    Raises
    ------
    SurfaceSingularityError
        If a fitted coordinate is at a pole of the surface parametrization.
    """
    if plan.tip_radius == 0:
        return plan.fingertips_palm
    surface = plan.surface_object()
    # object2palm takes one object pose at a time (and all fingers of it at once)
    return np.array([object2palm(surface, plan.object_rotation[k], plan.object_position[k], plan.fitted[k])
                     for k in range(plan.n_samples)]).reshape(plan.fingertips_palm.shape)
