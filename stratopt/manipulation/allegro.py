r"""The Allegro hand holding a sphere: the fitted stratified planner on another hand (issue 8).

The paper's pipeline — subsegments, Σ_fitted flows (eq. 35), joint trajectories
(eqs. 29–32), the Plan, the checks and the viewer — run unchanged on the Allegro right
hand of example-robot-data (index, middle, ring, thumb; 4 revolute joints each, so
every finger is redundant for a fingertip position).  What is specific to this hand:

* **Fingertips are spheres** of radius ρ = 0.012 m (the URDF's collision spheres on the
  ``link_*_tip`` frames, :attr:`Hand.tip_radius`).  The planner puts the fingertip
  frames on :class:`~hand_models.surfaces.OffsetSurface` (sphere, ρ) and the Plan
  records ``tip_radius``, so the checks measure contacts, free tips, clearance and
  force closure against the physical sphere.
* **The relocation policy** is :class:`NearestPointPolicy`: each finger goes back to
  the surface point nearest its home fingertip position, i.e. (for a sphere) to the
  same palm-frame point at every pose; its region is a ball of ``region_radius``
  about that point.  The paper's quadrants and x = ±y contacts are a policy of its
  own hand and do not apply.
* **The thumb is the pivot**: the default axis runs from the sphere's centre through
  the thumb's contact (:func:`pivot_axis`), so the thumb's contact does not move, the
  planner never relocates it and every 3-finger stance holds the thumb (index, middle
  and ring alone are not force closure: S_123 quality −0.18 at μ = 0.5).
* **The object frame** is turned so that the sphere's parametrization poles stay
  far (72°) from every contact of the task (:func:`pole_free_rotation`).
* **Redundancy** is resolved in the joint trajectories by a null-space pull toward
  the grasp posture :data:`ALLEGRO_GRASP_Q` (``null_target="start"``, gain
  :data:`ALLEGRO_NULL_GAIN`): the predictor's rates are
  :math:`\dot q_i = J_i^+ v_i + k N_i (q_{grasp} - q_i)`, the corrector is
  minimum-norm Gauss-Newton.  Joint-limit margins are checked from the URDF limits.
* **The grasp** (:data:`ALLEGRO_GRASP_Q`) was found by
  :func:`search_allegro_grasp`: a random search plus a hill climb over the 16 joint
  angles, the object being the sphere through the four fingertip centres (radius
  minus ρ); see its docstring and ``docs/allegro.md``.

Frames and units: the palm frame is Pinocchio's world frame of the Allegro URDF
(fingers along +z, the palm facing +x), metres and radians.  ``q`` is in Pinocchio's
joint order: index (joints 0–3), thumb (12–15), middle (4–7), ring (8–11).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from hand_models.surfaces import Sphere, Surface
from stratopt.errors import InvalidInputError, StratoptError
from stratopt.kinematics.hand import Hand
from stratopt.manipulation.policy import NearestPointPolicy
from stratopt.manipulation.task import ReorientationTask

__all__ = [
    "ALLEGRO_CHECK_OPTIONS",
    "ALLEGRO_FRICTION",
    "ALLEGRO_GRASP_Q",
    "ALLEGRO_NULL_GAIN",
    "ALLEGRO_SIGMA_MIN_THRESHOLD",
    "AllegroSphereSetup",
    "GraspReport",
    "allegro_sphere_task",
    "grasp_report",
    "pivot_axis",
    "plan_allegro_reorientation",
    "pole_free_rotation",
    "search_allegro_grasp",
    "sphere_through_fingertips",
]

#: The grasp (16,) [rad], Pinocchio order (index 0-3, thumb 4-7, middle 8-11, ring 12-15).  Found by
#: (4-8 min on 2 cores; every joint within its URDF range, see docs/allegro.md for its properties)::
#:
#:     best = search_allegro_grasp(200, n_random=2000, n_start=4, n_climb=1500)[0][1]
#:     ALLEGRO_GRASP_Q = search_allegro_grasp(201, q_init=best, n_climb=2000, step=0.02)[0][1]
#:
#: It holds a sphere of radius 36.23 mm centred at (95.2, 4.4, 6.2) mm in the palm frame.
ALLEGRO_GRASP_Q = np.array([
    -0.12794146796015432, 0.5007740990751415, 1.1501342196016713, 0.9718116237394893,   # index  (joints 0-3)
    1.0180828158527326, 0.864123233695867, 0.4514573069673891, 0.9820181909445818,      # thumb  (joints 12-15)
    0.0303451851386154, 0.7300761593623466, 0.45031710465427, 1.1142601308513658,       # middle (joints 4-7)
    0.1930246708504111, 0.740739059409392, 0.6768056839661281, 1.3001738715457305,      # ring   (joints 8-11)
])

#: Coulomb friction coefficient of the fingertip contacts (the paper's hand: 0.5 as well).
ALLEGRO_FRICTION = 0.5

#: sigma_min threshold [m/rad] of the checks for the Allegro hand (the paper's 0.05 is in unit link lengths).
ALLEGRO_SIGMA_MIN_THRESHOLD = 0.01

#: the thresholds an Allegro plan records in ``plan.task["check_options"]`` (used by ``stratopt check``).
ALLEGRO_CHECK_OPTIONS = {"friction": ALLEGRO_FRICTION, "sigma_min_threshold": ALLEGRO_SIGMA_MIN_THRESHOLD}

#: gain k [1/s] of the null-space pull toward the grasp posture.
ALLEGRO_NULL_GAIN = 1.0


# --------------------------------------------------------------------------- grasp geometry
def sphere_through_fingertips(hand: Hand, q, tip_radius: float | None = None) -> tuple[np.ndarray, float]:
    r"""The sphere a grasp holds: centre (3,) [m, palm frame] and radius [m].

    The four fingertip centres lie on the sphere of radius :math:`r + \rho` about the
    object's centre (each fingertip sphere touches the object), so the object is the
    circumsphere of the four fingertip frames shrunk by :math:`\rho`.

    Raises
    ------
    InvalidInputError
        If the hand has no 4 fingers, the fingertips are coplanar, or the radius is not positive.
    """
    tips = hand.fingertip_positions(q)
    if tips.shape[0] != 4:
        raise InvalidInputError(f"a sphere through the fingertips needs 4 fingers, the hand has {tips.shape[0]}")
    rho = hand.tip_radius if tip_radius is None else float(tip_radius)
    A = 2.0 * (tips[1:] - tips[0])
    b = np.sum(tips[1:] ** 2, axis=1) - np.sum(tips[0] ** 2)
    if abs(np.linalg.det(A)) < 1e-15:
        raise InvalidInputError("the four fingertips are (nearly) coplanar: no sphere passes through them")
    c = np.linalg.solve(A, b)
    r = float(np.mean(np.linalg.norm(tips - c, axis=1))) - rho
    if not r > 0:
        raise InvalidInputError(f"the fingertips' circumsphere is smaller than the fingertip radius {rho}")
    return c, r


@dataclass(frozen=True)
class GraspReport:
    r"""Properties of a grasp of an object by fingertip spheres (see :func:`grasp_report`).

    Attributes
    ----------
    gap : (F,) distance [m] between each fingertip sphere and the object (0: touching).
    contacts_palm : (F, 3) contact points (feet of the normals) in the palm frame [m].
    normals_palm : (F, 3) outward unit normals of the object at the contacts, palm frame.
    stance_quality : dict
        Ferrari-Canny quality (as :func:`stratopt.checks.force_closure_quality`) of every
        stance of at least 3 fingers at these contacts (``"S_123"``, ``"S_1234"`` ...) and,
        when asked, of the mixed stances of a relocation sweep (``"S_134+"``: finger 2
        lifted after a +delta rotation, fingers relocated before it at their home
        contacts, those after it still glued).
    clearance : float
        Smallest coal distance [m] from a collision geometry of the hand (fingertip
        spheres excluded) to the object (exact coal sphere/ellipsoid, no mesh).
    clearance_geometry : str
    finger_distance : float
        Smallest coal distance [m] between collision geometries of different fingers
        (fingertip spheres included; palm geometry excluded).
    sigma_min : (F,) [m/rad];  joint_margin : (nq,) [rad], URDF limits.
    """

    gap: np.ndarray
    contacts_palm: np.ndarray
    normals_palm: np.ndarray
    stance_quality: dict
    clearance: float
    clearance_geometry: str
    finger_distance: float
    sigma_min: np.ndarray
    joint_margin: np.ndarray
    extra: dict = field(default_factory=dict)

    @property
    def worst_stance(self) -> tuple[str, float]:
        """(label, quality) of the weakest stance."""
        k = min(self.stance_quality, key=self.stance_quality.get)
        return k, float(self.stance_quality[k])


class _Geometry:
    """The hand's collision geometry (coal objects) and which finger each belongs to; built once per hand."""

    def __init__(self, hand: Hand):
        import pinocchio as pin

        if not hand.urdf:
            raise InvalidInputError("grasp_report needs a hand built from URDF text (for its collision geometry)")
        self.hand = hand
        self.gm = pin.buildGeomFromUrdfString(hand.model, hand.urdf, pin.GeometryType.COLLISION,
                                              package_dirs=list(hand.package_dirs))
        self.gd = pin.GeometryData(self.gm)
        self.data = hand.model.createData()
        finger_of = {j: f.index for f in hand.fingers for j in f.joint_ids}
        tip_frames = {f.frame_id for f in hand.fingers}
        tip_joints = {hand.model.frames[f.frame_id].parentJoint: f for f in hand.fingers}
        radii = hand.tip_radii
        self.items = []  # (geometry id, name, finger or 0, on_tip)
        for k, g in enumerate(self.gm.geometryObjects):
            on_tip = g.parentFrame in tip_frames
            f = tip_joints.get(g.parentJoint)
            if not on_tip and f is not None and radii[f.index - 1] > 0:
                # a sphere centred on the tip frame, attached through a merged fixed joint
                M = hand.model.frames[f.frame_id].placement.inverse() * g.placement
                on_tip = bool(np.linalg.norm(M.translation) < 1e-9 and type(g.geometry).__name__ == "Sphere")
            self.items.append((k, g.name, finger_of.get(g.parentJoint, 0), on_tip))

    def placements(self, q):
        import coal
        import pinocchio as pin

        pin.forwardKinematics(self.hand.model, self.data, q)
        pin.updateGeometryPlacements(self.hand.model, self.data, self.gm, self.gd)
        return [coal.Transform3s(self.gd.oMg[k].rotation, self.gd.oMg[k].translation) for k, *_ in self.items]


_GEOMETRY_CACHE: dict[int, _Geometry] = {}


def _geometry(hand: Hand) -> _Geometry:
    g = _GEOMETRY_CACHE.get(id(hand))
    if g is None or g.hand is not hand:
        g = _GEOMETRY_CACHE[id(hand)] = _Geometry(hand)
    return g


def _coal_object(surface: Surface):
    import coal

    if isinstance(surface, Sphere):
        return coal.Sphere(surface.radius)
    if type(surface).__name__ == "Ellipsoid":
        return coal.Ellipsoid(surface.a, surface.b, surface.c)
    raise InvalidInputError(f"grasp_report supports a sphere or an ellipsoid, got a {surface.kind}")


def _clearances(geo: _Geometry, q, obj, T_obj, with_fingers: bool = True) -> tuple[float, str, float]:
    import coal

    req, res = coal.DistanceRequest(), coal.DistanceResult()
    T = geo.placements(q)
    objs = geo.gm.geometryObjects
    clear, name = math.inf, ""
    for (k, gname, _f, on_tip), Tk in zip(geo.items, T):
        if on_tip:
            continue
        res.clear()
        d = coal.distance(objs[k].geometry, Tk, obj, T_obj, req, res)
        if d < clear:
            clear, name = d, gname
    inter = math.inf
    if with_fingers:
        for a, b in itertools.combinations(range(len(geo.items)), 2):
            fa, fb = geo.items[a][2], geo.items[b][2]
            if fa == fb or fa == 0 or fb == 0:
                continue
            res.clear()
            inter = min(inter, coal.distance(objs[geo.items[a][0]].geometry, T[a], objs[geo.items[b][0]].geometry,
                                             T[b], req, res))
    return float(clear), name, float(inter)


def _quality(points, normals, friction, L):
    from stratopt.checks import force_closure_quality, grasp_wrenches

    return force_closure_quality(grasp_wrenches(points, normals, friction, torque_scale=L))


def _label(fingers) -> str:
    return "S_" + "".join(str(i) for i in fingers)


def grasp_report(hand: Hand, q, surface: Surface, centre, R_palm_object=None, *, friction: float = ALLEGRO_FRICTION,
                 tip_radius: float | None = None, axis=None, delta_deg: float | None = None,
                 order=None) -> GraspReport:
    r"""Gaps, contacts, force closure of every stance, clearance, σ_min and joint margins of a grasp.

    Parameters
    ----------
    hand : Hand (from URDF text: its collision geometry is used).
    q : (nq,) joint angles [rad].
    surface : Sphere or Ellipsoid (object frame) [m].
    centre : (3,) object origin in the palm frame [m];  R_palm_object : (3, 3), default identity.
    friction : Coulomb coefficient μ of the linearised cones (8 inscribed edges, as the checks).
    tip_radius : ρ [m], default ``hand.tip_radius``.
    axis, delta_deg : optional palm-frame rotation axis and angle [deg] of one subsegment:
        adds the mixed stances of a relocation sweep after a ±delta rotation (the
        stances fitted stratified manipulation passes through, eq. 35).
    order : sequence of 1-based fingers, the relocation order (default 1, 2, ..., F).

    Notes
    -----
    Wrench torques are about the object origin scaled by ``surface.bounding_radius``
    (as :mod:`stratopt.checks`), so the qualities are comparable with the plan checks.
    """
    from stratopt.kinematics.fitted_map import object2palm, palm2object
    from stratopt.kinematics.so3 import axis_angle

    q = np.asarray(q, dtype=float)
    c = np.asarray(centre, dtype=float).reshape(3)
    R = np.eye(3) if R_palm_object is None else np.asarray(R_palm_object, dtype=float)
    rho = hand.tip_radius if tip_radius is None else float(tip_radius)
    F = hand.n_fingers
    tips = hand.fingertip_positions(q)
    uvz = palm2object(surface, R, c, tips)
    gap = uvz[:, 2] - rho
    on = uvz.copy()
    on[:, 2] = 0.0
    contacts = object2palm(surface, R, c, on)
    normals = surface.normal(uvz[:, 0], uvz[:, 1]) @ R.T
    L = float(surface.bounding_radius)
    quality = {}
    for k in range(3, F + 1):
        for S in itertools.combinations(range(F), k):
            idx = list(S)
            quality[_label(i + 1 for i in S)] = _quality(contacts[idx] - c, normals[idx], friction, L)
    if axis is not None and delta_deg is not None:
        order = list(range(1, F + 1)) if order is None else [int(i) for i in order]
        if sorted(order) != list(range(1, F + 1)):
            raise InvalidInputError(f"order must be a permutation of 1..{F}, got {order}")
        for sgn in (1.0, -1.0):
            Rd = axis_angle(axis, sgn * math.radians(delta_deg))
            glued_p = (contacts - c) @ Rd.T
            glued_n = normals @ Rd.T
            # relocated fingers: their reference contact on the rotated object (nearest point to home)
            home = palm2object(surface, Rd @ R, c, contacts)
            home[:, 2] = 0.0
            home_p = object2palm(surface, Rd @ R, c, home) - c
            home_n = surface.normal(home[:, 0], home[:, 1]) @ (Rd @ R).T
            for k, lifted in enumerate(order):
                idx = [i for i in range(1, F + 1) if i != lifted]
                done = set(order[:k])
                P = np.array([home_p[i - 1] if i in done else glued_p[i - 1] for i in idx])
                N = np.array([home_n[i - 1] if i in done else glued_n[i - 1] for i in idx])
                quality[_label(idx) + ("+" if sgn > 0 else "-")] = _quality(P, N, friction, L)
    import coal

    geo = _geometry(hand)
    T_obj = coal.Transform3s(R, c)
    clear, cname, inter = _clearances(geo, q, _coal_object(surface), T_obj)
    return GraspReport(gap, contacts, normals, quality, clear, cname, inter, hand.sigma_min(q),
                       hand.joint_limit_margins(q), {"tip_radius": rho, "friction": friction})


# --------------------------------------------------------------------------- the task
@dataclass(frozen=True)
class AllegroSphereSetup:
    """Everything :func:`stratopt.manipulation.plan_reorientation` needs for the Allegro task.

    Attributes
    ----------
    hand : Hand (Allegro right hand, ρ = 0.012 m fingertip spheres).
    surface : Sphere, radius [m] (object frame = sphere centre, axes parallel to the palm's at the start).
    policy : NearestPointPolicy (home points = the grasp's fingertip centres, palm frame).
    task : ReorientationTask (axis, angle, subsegments, lift, ``p_object`` = the centre).
    q_start : (16,) the grasp [rad].
    check_options : dict, thresholds of :func:`stratopt.checks.check_plan` for this hand.
    null_gain : float [1/s];  null_target : "start" (the grasp posture).
    """

    hand: Hand
    surface: Sphere
    policy: NearestPointPolicy
    task: ReorientationTask
    q_start: np.ndarray
    check_options: dict
    null_gain: float = ALLEGRO_NULL_GAIN
    null_target: str = "start"

    @property
    def centre(self) -> np.ndarray:
        """Sphere centre (3,) in the palm frame [m]."""
        return np.asarray(self.task.p_object, dtype=float)

    @property
    def radius(self) -> float:
        """Sphere radius [m]."""
        return self.surface.radius

    def plan_kwargs(self) -> dict:
        """Keyword arguments of :func:`plan_reorientation` (everything but the method)."""
        return {"task": self.task, "hand": self.hand, "surface": self.surface, "policy": self.policy,
                "q_start": self.q_start, "check_options": dict(self.check_options),
                "null_gain": self.null_gain, "null_target": self.null_target}


def allegro_sphere_task(axis="thumb", angle_deg: float = 30.0, *, max_segment_deg: float = 5.0,
                        lift: float = 0.01, region_radius: float = 0.012, q_grasp=None,
                        hand: Hand | None = None) -> AllegroSphereSetup:
    r"""The Allegro right hand holding a sphere in :data:`ALLEGRO_GRASP_Q`; reorient it by ``angle_deg`` about ``axis``.

    The sphere is the one the grasp holds (:func:`sphere_through_fingertips`: centre
    and radius from the four fingertip centres, minus ρ); its pose does not change
    while it turns about its centre.

    Parameters
    ----------
    axis : (3,) palm-frame rotation axis through the sphere centre, or ``"thumb"``
        (default): from the centre through the thumb's contact, :func:`pivot_axis`.
        About that axis the thumb's contact does not move, so the thumb never
        relocates and every stance holds the thumb; about another axis the thumb
        relocates too and the stance S_123 (index, middle, ring alone) occurs, which
        this grasp does not hold in force closure (the checks say so).
    angle_deg : total rotation [deg].
    max_segment_deg : largest subsegment [deg]; after each, the index, middle and ring
        fingers relocate.  The grasp was searched for subsegments of 5 deg.
    lift : height [m] of a relocating fingertip sphere above the object.
    region_radius : radius [m] of each finger's region about its home point (a
        subsegment snaps before a glued fingertip leaves it).
    q_grasp : (16,), optional; another grasp (the sphere is recomputed from it).
    hand : Hand, optional; default ``Hand.allegro()``.
    """
    hand = hand or Hand.allegro()
    q = np.array(ALLEGRO_GRASP_Q if q_grasp is None else q_grasp, dtype=float)
    if q.shape != (hand.nq,):
        raise InvalidInputError(f"q_grasp must have shape ({hand.nq},), got {q.shape}")
    centre, r = sphere_through_fingertips(hand, q)
    if isinstance(axis, str):
        if axis != "thumb":
            raise InvalidInputError(f"axis must be a 3-vector or 'thumb', got {axis!r}")
        axis = pivot_axis(hand, q)
    tips = hand.fingertip_positions(q)
    policy = NearestPointPolicy(tips, region_radius)
    R_start = pole_free_rotation((tips - centre) / np.linalg.norm(tips - centre, axis=1, keepdims=True), axis,
                                 angle_deg)
    task = ReorientationTask(axis=axis, angle_deg=angle_deg, max_segment_deg=max_segment_deg, lift=lift,
                             region_margin=0.0, R_start=R_start, p_object=centre)
    return AllegroSphereSetup(hand, Sphere(r), policy, task, q, dict(ALLEGRO_CHECK_OPTIONS))


def pole_free_rotation(directions, axis, angle_deg: float, n_candidates: int = 4000) -> np.ndarray:
    r"""A start orientation R_palm_object (3, 3) whose z axis keeps the sphere's poles away from the contacts.

    The parametrization of :class:`Sphere` is singular at u = ±π/2 (the object-frame
    ±z axis).  During the task a finger's contact, in the object frame, is its home
    direction turned back by the object's rotation, :math:`R(arphi)^T n_i` for
    :math:`arphi` between 0 and ``angle_deg`` (glued contacts move with the object
    and stay on that arc).  The z axis is the candidate direction (of a Fibonacci
    sphere of ``n_candidates``) whose smallest angle to ±every such point is largest;
    x and y complete a right-handed frame.

    Parameters
    ----------
    directions : (F, 3) unit contact directions from the centre, palm frame, at the start.
    axis : (3,) rotation axis (palm frame);  angle_deg : total rotation [deg].
    """
    from stratopt.kinematics.so3 import axis_angle, unit_axis

    n = np.asarray(directions, dtype=float)
    a = unit_axis(axis)
    phis = np.radians(np.linspace(0.0, float(angle_deg), 61))
    pts = np.concatenate([n @ axis_angle(a, phi) for phi in phis])  # rows: R(phi)^T n_i
    k = np.arange(n_candidates) + 0.5
    z = 1.0 - 2.0 * k / n_candidates
    t = math.pi * (1.0 + 5.0**0.5) * k
    cand = np.column_stack([np.sqrt(1.0 - z * z) * np.cos(t), np.sqrt(1.0 - z * z) * np.sin(t), z])
    worst = np.abs(cand @ pts.T).max(axis=1)  # cos of the smallest angle to +-every point
    d = cand[int(np.argmin(worst))]
    x = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(d, x), d])


def pivot_axis(hand: Hand, q, finger: int = 4) -> np.ndarray:
    """Unit axis (3,) from the held sphere's centre through ``finger``'s contact (palm frame; default the thumb)."""
    c, _ = sphere_through_fingertips(hand, q)
    a = hand.fingertip_positions(q)[hand.finger(finger).index - 1] - c
    return a / np.linalg.norm(a)


def plan_allegro_reorientation(method: str = "fitted-stratified", setup: AllegroSphereSetup | None = None, *,
                               check: bool = True, dt: float = 0.01, progress=None, **task_kwargs):
    """Plan the Allegro task with :func:`plan_reorientation`; ``task_kwargs`` go to :func:`allegro_sphere_task`.

    Returns the :class:`~stratopt.plan.Plan` (``tip_radius`` 0.012, ``task["check_options"]``
    = :data:`ALLEGRO_CHECK_OPTIONS`); with ``check`` it raises
    :class:`~stratopt.errors.InfeasibleTaskError` naming a failing check.
    """
    from stratopt.manipulation.planners import plan_reorientation

    setup = setup or allegro_sphere_task(**task_kwargs)
    return plan_reorientation(method, dt=dt, check=check, progress=progress, **setup.plan_kwargs())


# --------------------------------------------------------------------------- how the grasp was found
def _pivot_score(hand: Hand, q, *, pivot: int, friction: float, delta: float, sigma_floor: float,
                 radius_range: tuple[float, float]):
    """(score, details): the smallest of the normalised margins below; > 0 means all are met."""
    import coal

    from stratopt.kinematics.so3 import axis_angle

    rho = hand.tip_radius
    try:
        c, r = sphere_through_fingertips(hand, q, rho)
    except InvalidInputError:
        return -1e9, None
    if not 0.5 * radius_range[0] < r < 2 * radius_range[1]:
        return -1e9, None
    tips = hand.fingertip_positions(q)
    F = hand.n_fingers
    n = (tips - c) / (r + rho)
    axis = n[pivot - 1]
    order = [i for i in range(1, F + 1) if i != pivot]
    quality = {"S_" + "".join(map(str, range(1, F + 1))): _quality(r * n, n, friction, r)}
    rotated = []
    for sgn in (1.0, -1.0):
        m = n @ axis_angle(axis, sgn * delta).T
        rotated.append(m)
        for k, lifted in enumerate(order):
            idx = [i for i in range(1, F + 1) if i != lifted]
            N = np.array([n[i - 1] if i in order[:k] or i == pivot else m[i - 1] for i in idx])
            quality[_label(idx) + ("+" if sgn > 0 else "-")] = _quality(r * N, N, friction, r)
    sig, marg = hand.sigma_min(q).min(), hand.joint_limit_margins(q).min()
    terms = {"force_closure": min(quality.values()) / 0.01, "radius_low": (r - radius_range[0]) / 0.005,
             "radius_high": (radius_range[1] - r) / 0.005}
    if min(min(terms.values()), (sig - sigma_floor) / 0.005, (marg - 0.05) / 0.1) < -3:
        return min(terms.values()) - 10, None  # far off: skip the expensive distance queries
    geo = _geometry(hand)
    obj, T_obj = coal.Sphere(r), coal.Transform3s(np.eye(3), c)
    clear, _, inter = _clearances(geo, q, obj, T_obj)
    clears = [clear]
    for m in rotated:
        qr = np.array(q, dtype=float)
        try:
            for f in hand.fingers:
                qr = hand.solve_finger_ik(f.index, c + (r + rho) * m[f.index - 1], qr, null_target=q, null_gain=0.5,
                                          wrap=False, respect_limits=False)
        except StratoptError:  # unreachable after the rotation
            return -20.0, None
        clears.append(_clearances(geo, qr, obj, T_obj, with_fingers=False)[0])
        sig, marg = min(sig, hand.sigma_min(qr).min()), min(marg, hand.joint_limit_margins(qr).min())
    terms.update({"sigma_min": (sig - sigma_floor) / 0.005, "joint_margin": (marg - 0.05) / 0.1,
                  "clearance": (min(clears) - 0.0005) / 0.002, "finger_distance": (inter - 0.001) / 0.002})
    return min(terms.values()), {"centre": c, "radius": r, "axis": axis, "quality": quality, "clearance": min(clears),
                                 "finger_distance": inter, "sigma_min": sig, "joint_margin": marg, "terms": terms}


def search_allegro_grasp(seed: int = 0, *, q_init=None, n_random: int = 2000, n_start: int = 4, n_climb: int = 800,
                         step: float = 0.05, pivot: int = 4,
                         friction: float = ALLEGRO_FRICTION * math.cos(math.pi / 8),
                         delta_deg: float = 5.0, sigma_floor: float = 0.018,
                         radius_range: tuple[float, float] = (0.025, 0.05), hand: Hand | None = None,
                         progress=None) -> list[tuple[float, np.ndarray, dict]]:
    r"""Search a pivot grasp of a sphere: how :data:`ALLEGRO_GRASP_Q` was found (minutes; not run by the tests).

    A candidate is a configuration q; its object is the sphere through the four
    fingertip centres (:func:`sphere_through_fingertips`), its rotation axis runs from
    the centre through the ``pivot`` finger's contact (the thumb: it never relocates),
    and the other fingers relocate in turn after each subsegment of ``delta_deg``.  The
    score is the smallest of these normalised margins (> 0: all met):

    * force closure of S_1234 and of every stance of the relocation sweep after a
      ±delta rotation (relocated fingers at home, the others still glued), / 0.01, with
      ``friction`` = 0.5 cos(π/8) = 0.462 by default: every 8-edge cone inscribed in the
      cone of μ = 0.5 contains the circular cone of 0.462 and so the search's 8-edge
      cone, hence a quality found here bounds from below the checks' quality at
      μ = 0.5 whatever the orientation of their cone edges (which turn with the object);
    * σ_min − ``sigma_floor`` [m/rad], / 0.005, and joint margin − 0.05 rad, / 0.1, at the
      grasp and at the postures after ±delta (IK with the null-space pull to q);
    * link clearance − 0.5 mm (coal, exact sphere, fingertip spheres excluded), / 2 mm,
      at the same three postures; distance between different fingers − 1 mm, / 2 mm;
    * radius within ``radius_range`` [m], / 5 mm.

    ``n_random`` configurations uniform in the middle 80 % of every joint's range
    seed a pool (or ``q_init``, (16,) or (k, 16), is climbed directly); the best
    ``n_start`` are hill-climbed for ``n_climb`` steps: with probability 0.6 a Gaussian
    step (σ = ``step`` rad, decaying by 0.75 every 200 steps) on a random 30 % of the
    joints, else a self-motion step (a finger's null-space direction, tips fixed);
    a step is kept if it raises the score.

    Returns
    -------
    list of (score, q (16,), details), best first.
    """
    hand = hand or Hand.allegro()
    rng = np.random.default_rng(seed)
    say = progress or (lambda _m: None)
    lo, hi = hand.lower, hand.upper
    kw = {"pivot": pivot, "friction": friction, "delta": math.radians(delta_deg), "sigma_floor": sigma_floor,
          "radius_range": radius_range}
    if q_init is not None:
        starts = [np.asarray(x, dtype=float) for x in np.atleast_2d(q_init)]
    else:
        pool = []
        for _ in range(n_random):
            q = lo + (hi - lo) * rng.uniform(0.1, 0.9, hand.nq)
            pool.append((_pivot_score(hand, q, **kw)[0], q))
        pool.sort(key=lambda x: -x[0])
        starts = [q for _, q in pool[:n_start]]
        say(f"pool of {n_random}: best scores {[round(s, 2) for s, _ in pool[:n_start]]}")
    out = []
    for q in starts:
        s, e = _pivot_score(hand, q, **kw)
        sd = step
        for k in range(n_climb):
            if rng.uniform() < 0.6:
                qn = np.clip(q + rng.normal(0, sd, hand.nq) * (rng.uniform(size=hand.nq) < 0.3), lo + 0.02, hi - 0.02)
            else:
                f = hand.fingers[int(rng.integers(hand.n_fingers))]
                J = hand.fingertip_jacobians(q)[f.index - 1]
                qn = q.copy()
                qn[f.idx_q] += rng.normal(0, 0.1) * np.linalg.svd(J)[2][-1]
                try:
                    qn = hand.solve_finger_ik(f.index, hand.fingertip_positions(q)[f.index - 1], qn, null_gain=0.0,
                                              wrap=False, respect_limits=False)
                except StratoptError:  # no IK solution along the self-motion: try another step
                    continue
            sn, en = _pivot_score(hand, qn, **kw)
            if sn > s and en is not None:
                q, s, e = qn, sn, en
            if k % 200 == 199:
                sd = max(0.75 * sd, 0.005)
        say(f"climbed to score {s:.3f}")
        out.append((float(s), q, e))
    out.sort(key=lambda x: -x[0])
    return out
