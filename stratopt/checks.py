r"""Checks of a :class:`~stratopt.plan.Plan`, recomputed from the plan with Pinocchio and the surface.

Nothing here trusts a planner's bookkeeping: fingertip positions come from Pinocchio
forward kinematics of ``plan.q`` on the model built from ``plan.hand_urdf``, distances
from the surface (Newton projection along the normal, section 5 of [HLP]_) and from
coal distance queries between the URDF's collision geometry and a convex mesh of the
surface.  ``plan.fitted`` is used only as the starting guess of the projection, and
``plan.in_contact`` only to say which fingers the plan *claims* touch the object.

Every check reports its worst value, the time and the finger where it occurs:

==================== ============================================= ========== ==============
name                 worst value                                   pass if    unit
==================== ============================================= ========== ==============
contact_drift        max over contact intervals of |p_o(t) -       <= 1e-6    length
                     p_o(t_start)|, fingertip p_o = R^T (p - p_o)
                     in the object frame
contact_on_surface   max |signed distance| of fingertips in        <= 1e-6    length
                     contact
free_tip_outside     min signed distance of free fingertips        >= 0       length
quadrant             min of the workspace policy's margin (paper:  >= 0       length
                     min(s_x x, s_y y), palm frame)
sigma_min            min sigma_min of each finger's 3 x n_i        >= 0.05    length/rad
                     linear Jacobian (eq. 2)
joint_limits         min(q - lower, upper - q) over finger joints  >= 0       rad
link_clearance       min coal distance from every finger (and      >= 0       length
                     palm) collision geometry to the object,
                     minus the mesh error
finger_clearance     min coal distance between the collision       >= 0       length
                     geometries of two different fingers
                     (fingertip geometry included, palm not)
force_closure        min over the stances that occur of the        >= 1e-6    1 (normalised
                     Ferrari-Canny radius of the origin-centred               wrench)
                     ball in the hull of the primitive wrenches
==================== ============================================= ========== ==============

With fingertip spheres (``plan.tip_radius`` = rho > 0, e.g. the Allegro hand) the
distances are those of the fingertip *sphere*: ``contact_on_surface`` is
|sd - rho|, ``free_tip_outside`` sd - rho (sd: signed distance of the fingertip frame,
the sphere's centre, to ``plan.surface``), and force closure uses the contact points
centre - rho n.  rho = 0 is the paper's point contact.  Thresholds left unset come from
``plan.task["check_options"]`` when the plan carries them, else from
:data:`DEFAULT_CHECK_OPTIONS`.

Lengths are in the model's unit (the paper's hand: link lengths).  Definitions,
frames, approximation errors (mesh, linearised friction cones, sampling between
plan samples) and measured timings are in ``docs/checks.md``.

Example
-------
>>> from stratopt.checks import check_plan          # doctest: +SKIP
>>> report = check_plan(plan, friction=0.5)         # doctest: +SKIP
>>> report.passed, report.failed                    # doctest: +SKIP
(True, ())
>>> print(report.table())                           # doctest: +SKIP
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from stratopt.errors import (
    InvalidInputError,
    PlanFormatError,
    ProjectionError,
    StratoptError,
    SurfaceSingularityError,
    UnsupportedModelError,
)

__all__ = [
    "CHECK_NAMES",
    "DEFAULT_CHECK_OPTIONS",
    "DEFAULT_CONE_EDGES",
    "DEFAULT_MESH_RESOLUTION",
    "PAPER_QUADRANTS",
    "PLAN_CHECK_OPTIONS",
    "CheckReport",
    "CheckResult",
    "QuadrantPolicy",
    "check_plan",
    "force_closure_quality",
    "grasp_wrenches",
]

#: the names of the checks, in report order (a public contract).
CHECK_NAMES: tuple[str, ...] = (
    "contact_drift",
    "contact_on_surface",
    "free_tip_outside",
    "quadrant",
    "sigma_min",
    "joint_limits",
    "link_clearance",
    "finger_clearance",
    "force_closure",
)

#: (n_u, n_v) of the surface mesh used for link clearance (error 7.5e-4 on the egg, measured per build).
DEFAULT_MESH_RESOLUTION: tuple[int, int] = (64, 128)

#: edges of the inscribed polyhedral friction cone.
DEFAULT_CONE_EDGES: int = 8

#: the thresholds of :func:`check_plan` when neither the caller nor the plan sets them.
DEFAULT_CHECK_OPTIONS: dict[str, float] = {
    "friction": 0.5,
    "sigma_min_threshold": 0.05,
    "joint_margin_threshold": 0.0,
    "drift_tol": 1e-6,
    "surface_tol": 1e-6,
    "free_tip_threshold": 0.0,
    "quadrant_threshold": 0.0,
    "clearance_threshold": 0.0,
    "finger_clearance_threshold": 0.0,
    "force_closure_threshold": 1e-6,
}

#: the key of ``plan.task`` holding the plan's recommended thresholds (a dict, keys of DEFAULT_CHECK_OPTIONS).
PLAN_CHECK_OPTIONS = "check_options"

#: rotation matrices further than this from orthonormal are rejected (a malformed plan).
_ROTATION_TOL = 1e-6

#: GJK and EPA tolerances of the finger-clearance queries.  coal's default 1e-6 overestimated a
#: cylinder-cylinder distance of 1.4 by 2.3e-6 (GJK) on the default plan and a 0.0059 overlap of two
#: crossing cylinders by 3.5e-7 (EPA); with 1e-9 both agree with closed forms to 1e-9 / 1e-15, at no
#: measurable cost (0.100 vs 0.099 s on the default plan).
_FINGER_COAL_TOLERANCE = 1e-9


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check.

    Attributes
    ----------
    name : str
        One of :data:`CHECK_NAMES`.
    passed : bool
        True if the check holds (also True when it is not applicable).
    worst : float or None
        The worst value over the plan (a max for ``comparison == "<="``, a min for
        ``">="``); None when nothing was measured (not applicable, or no sample
        concerned, e.g. no free fingertip).
    time : float or None
        ``plan.times[k]`` [s] of the sample where ``worst`` occurs (for force closure:
        the start of the worst stance).
    finger : int or None
        1-based finger where ``worst`` occurs (None when not finger-specific).
    threshold : float
    comparison : str
        ``"<="`` (worst must not exceed the threshold) or ``">="``.
    unit : str
    detail : str
        One human-readable line (what, where: joint, geometry, stance ...).
    applicable : bool
        False when the check does not apply to this plan (e.g. no quadrant policy).
    extra : dict
        JSON-ready extra information (per-finger worst values, stances, error bounds).
    """

    name: str
    passed: bool
    worst: float | None
    time: float | None
    finger: int | None
    threshold: float
    comparison: str
    unit: str
    detail: str = ""
    applicable: bool = True
    extra: dict = field(default_factory=dict, compare=False, hash=False)
    sample: int | None = None

    @property
    def status(self) -> str:
        """``"PASS"``, ``"FAIL"`` or ``"N/A"``."""
        if not self.applicable:
            return "N/A"
        return "PASS" if self.passed else "FAIL"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "name": self.name,
            "status": self.status,
            "passed": self.passed,
            "applicable": self.applicable,
            "worst": self.worst,
            "time": self.time,
            "sample": self.sample,
            "finger": self.finger,
            "threshold": self.threshold,
            "comparison": self.comparison,
            "unit": self.unit,
            "detail": self.detail,
            "extra": self.extra,
        }


@dataclass(frozen=True)
class CheckReport:
    """All check results of one plan.

    Attributes
    ----------
    results : tuple of CheckResult
        In the order of :data:`CHECK_NAMES`.
    parameters : dict
        The thresholds and options the checks ran with.
    timings : dict
        Seconds spent per stage (``"kinematics"``, each check name, ``"total"``).
    n_samples : int
    """

    results: tuple[CheckResult, ...]
    parameters: dict = field(default_factory=dict, compare=False, hash=False)
    timings: dict = field(default_factory=dict, compare=False, hash=False)
    n_samples: int = 0

    @property
    def passed(self) -> bool:
        """True if every applicable check passed."""
        return all(r.passed for r in self.results)

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the failing checks."""
        return tuple(r.name for r in self.results if not r.passed)

    def result(self, name: str) -> CheckResult:
        """The result of check ``name``; :class:`InvalidInputError` lists the valid names."""
        for r in self.results:
            if r.name == name:
                return r
        raise InvalidInputError(f"unknown check {name!r}; checks: {', '.join(r.name for r in self.results)}")

    __getitem__ = result

    def worst(self, name: str) -> float | None:
        """Worst value of check ``name``."""
        return self.result(name).worst

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``passed``, ``failed``, every result, parameters, timings)."""
        return {
            "passed": self.passed,
            "failed": list(self.failed),
            "n_samples": self.n_samples,
            "results": [r.to_dict() for r in self.results],
            "parameters": self.parameters,
            "timings": self.timings,
        }

    def table(self) -> str:
        """A readable table: check, worst, at t, finger, threshold, result; then a summary line."""
        head = ("check", "worst", "at t [s]", "finger", "threshold", "unit", "result")
        rows = [head]
        for r in self.results:
            rows.append((
                r.name,
                "-" if r.worst is None else f"{r.worst:.4g}",
                "-" if r.time is None else f"{r.time:.3f}",
                "-" if r.finger is None else str(r.finger),
                f"{r.comparison} {r.threshold:g}",
                r.unit,
                r.status,
            ))
        widths = [max(len(row[c]) for row in rows) for c in range(len(head))]
        lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        for r in self.results:
            if r.detail:
                lines.append(f"  {r.name}: {r.detail}")
        n_app = sum(r.applicable for r in self.results)
        if self.passed:
            lines.append(f"all {n_app} applicable checks pass ({self.n_samples} samples)")
        else:
            lines.append(f"FAILED: {', '.join(self.failed)}")
        return "\n".join(lines)


# --------------------------------------------------------------------- workspace policy
@dataclass(frozen=True)
class QuadrantPolicy:
    r"""Each finger keeps a palm-frame quadrant of the xy plane (section 2, Fig. 3 of [HLP]_).

    The margin of fingertip i at palm position (x, y, z) is
    :math:`\min(s_{x,i} x,\ s_{y,i} y)` [length]: the distance to the nearer quadrant
    boundary, negative once the fingertip has crossed it.

    Attributes
    ----------
    signs : tuple of (int, int)
        (s_x, s_y) per finger in finger order; ``None`` for a finger without a quadrant.
    name : str
    """

    signs: tuple
    name: str = "quadrants"

    def region_margin(self, fingertips_palm) -> np.ndarray:
        """Margins (..., F) of palm-frame fingertips (..., F, 3); NaN for unconstrained fingers."""
        p = np.asarray(fingertips_palm, dtype=float)
        if p.shape[-2] != len(self.signs):
            raise InvalidInputError(
                f"quadrant policy {self.name!r} is for {len(self.signs)} fingers; the plan has {p.shape[-2]}"
            )
        out = np.full(p.shape[:-1], np.nan)
        for i, s in enumerate(self.signs):
            if s is not None:
                out[..., i] = np.minimum(s[0] * p[..., i, 0], s[1] * p[..., i, 1])
        return out


#: The paper's quadrants: finger 1 x>0,y>0; 2 x>0,y<0; 3 x<0,y>0; 4 x<0,y<0 (the bases T_p0f1..4).
PAPER_QUADRANTS = QuadrantPolicy(((1, 1), (1, -1), (-1, 1), (-1, -1)), name="paper")


def _resolve_policy(quadrants, plan):
    """(callable (T, F, 3) -> (T, F), name) or (None, reason)."""
    if isinstance(quadrants, str):
        if quadrants == "auto":
            if plan.hand_name == "paper":
                return PAPER_QUADRANTS.region_margin, PAPER_QUADRANTS.name
            return None, f"no quadrant policy for hand {plan.hand_name!r} (quadrants are the paper hand's policy)"
        if quadrants == "paper":
            if plan.n_fingers != 4:
                raise InvalidInputError(f"the paper's quadrant policy is for 4 fingers; this plan has {plan.n_fingers}")
            return PAPER_QUADRANTS.region_margin, PAPER_QUADRANTS.name
        if quadrants == "none":
            return None, "quadrant check switched off"
        raise InvalidInputError(f"unknown quadrant policy {quadrants!r}; allowed: 'auto', 'paper', 'none', None, "
                                "a policy object with region_margin(tips_palm) or a callable")
    if quadrants is None:
        return None, "quadrant check switched off"
    if hasattr(quadrants, "region_margin"):
        return quadrants.region_margin, str(getattr(quadrants, "name", type(quadrants).__name__))
    if callable(quadrants):
        return quadrants, str(getattr(quadrants, "__name__", "custom"))
    raise InvalidInputError(f"quadrants must be 'auto', 'paper', None or a policy, got {type(quadrants).__name__}")


# ------------------------------------------------------------------- cached geometry
@dataclass(frozen=True)
class _ObjectHull:
    """The convex hull of the surface mesh as a coal.Convex, with its error estimate."""

    convex: Any
    vertices: np.ndarray
    mesh_error: float
    resolution: tuple[int, int]
    build_time: float


def _vec3s(points: np.ndarray):
    import coal

    out = coal.StdVec_Vec3s()
    out.extend([np.array(p, dtype=float) for p in points])
    return out


@lru_cache(maxsize=8)
def _object_hull(surface_key: tuple, n_u: int, n_v: int) -> _ObjectHull:
    """Build the hull once per (surface, resolution) and estimate how far the surface lies outside it."""
    import coal
    from scipy.spatial import ConvexHull

    from hand_models.surfaces import surface_from_dict

    t0 = time.perf_counter()
    surface = surface_from_dict({"kind": surface_key[0], "params": json.loads(surface_key[1])})
    if n_v > 250:  # coal stores at most 255 neighbours per vertex; the poles have n_v
        raise InvalidInputError(f"mesh resolution n_v = {n_v} is too large for coal's convex hull; allowed n_v <= 250")
    mesh = surface.mesh(n_u, n_v)
    V = np.asarray(mesh.vertices, dtype=float)
    hull = ConvexHull(V)
    if len(hull.vertices) != len(V):
        # a vertex strictly inside the hull: the surface is not convex
        raise UnsupportedModelError(
            f"link clearance needs a convex surface; {len(V) - len(hull.vertices)} of the {surface.kind}'s mesh "
            "vertices lie inside the convex hull"
        )
    convex = coal.Convex.convexHull(_vec3s(V), True, "Qt")
    # the hull is inscribed (its vertices lie on the surface, and the surface is convex), so the
    # surface bulges out of it between the vertices: measure by how much at the centres and edge
    # midpoints of the parameter cells, where the bulge is largest.
    us = np.linspace(-math.pi / 2, math.pi / 2, n_u + 1)
    vs = np.linspace(-math.pi, math.pi, n_v + 1)
    uc, vc = 0.5 * (us[:-1] + us[1:]), 0.5 * (vs[:-1] + vs[1:])
    samples = [np.meshgrid(uc, vc, indexing="ij"), np.meshgrid(uc, vs[:-1], indexing="ij"),
               np.meshgrid(us[1:-1], vc, indexing="ij")]
    pts = np.concatenate([surface.point(a.reshape(-1), b.reshape(-1)) for a, b in samples])
    tiny = coal.Sphere(1e-12)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    eye = coal.Transform3s()
    fn = coal.ComputeDistance(tiny, convex)
    err = 0.0
    for p in pts:
        res.clear()
        err = max(err, float(fn(coal.Transform3s(np.eye(3), p), eye, req, res)))
    return _ObjectHull(convex, V, err, (n_u, n_v), time.perf_counter() - t0)


@dataclass(frozen=True)
class _HandGeometry:
    """Pinocchio model, collision geometry and which finger each geometry belongs to.

    ``geom_*`` are the geometries of link clearance (fingers and palm, the fingertip zone
    excluded); ``finger_geom_*`` those of finger clearance (every geometry whose parent
    joint is a finger joint, fingertip geometry included) and ``finger_pairs`` the pairs
    (indices into ``finger_geom_ids``) on two different fingers.
    """

    hand: Any
    geom_model: Any
    geom_ids: tuple[int, ...]
    geom_names: tuple[str, ...]
    geom_finger: tuple[int | None, ...]
    geom_radius: np.ndarray
    excluded: tuple[str, ...]
    joint_finger: dict
    finger_geom_ids: tuple[int, ...] = ()
    finger_geom_names: tuple[str, ...] = ()
    finger_geom_finger: tuple[int, ...] = ()
    finger_geom_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    finger_pairs: tuple[tuple[int, int], ...] = ()
    unpaired: tuple[str, ...] = ()


@contextmanager
def _captured_stderr():
    """Redirect the process's stderr (fd 2) into a buffer: urdfdom prints its parse errors there from C++."""
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        box: list[str] = []
        try:
            yield box
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            box.append(tmp.read().decode("utf-8", "replace"))


def _first_line(err: BaseException, captured: list[str]) -> str:
    for text in (str(err), *captured):
        for line in text.splitlines():
            if line.strip():
                return line.strip()
    return type(err).__name__


@lru_cache(maxsize=8)
def _hand_geometry(urdf: str, tip_frames: tuple[str, ...], name: str, package_dirs: tuple[str, ...],
                   exclude: tuple[str, ...] | None) -> _HandGeometry:
    import pinocchio as pin

    from stratopt.kinematics.hand import Hand

    try:
        with _captured_stderr() as said:
            hand = Hand.from_urdf_string(urdf, tip_frames, name=name, package_dirs=package_dirs)
    except InvalidInputError as err:
        raise PlanFormatError(f"plan field 'hand_urdf': {_first_line(err, said)}") from err
    model = hand.model
    try:
        with _captured_stderr() as said:
            gm = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.COLLISION, package_dirs=list(package_dirs))
    except Exception as err:  # Pinocchio: RuntimeError/ValueError on missing meshes
        raise PlanFormatError(f"cannot load the collision geometry of the plan's URDF: {_first_line(err, said)} "
                              f"(package_dirs: {list(package_dirs) or 'none'})") from err
    joint_finger = {}
    for f in hand.fingers:
        for j in f.joint_ids:
            joint_finger[j] = f.index
    tip_ids = {f.frame_id for f in hand.fingers}
    tip_names = set(tip_frames)
    names = [g.name for g in gm.geometryObjects]
    if exclude is not None:
        unknown = sorted(set(exclude) - set(names))
        if unknown:
            raise InvalidInputError(f"unknown collision geometries {unknown}; geometries: {', '.join(names)}")
    # finger bases (joint 1 of each finger) for naming palm geometry after the nearest finger
    data = model.createData()
    pin.forwardKinematics(model, data, hand.neutral())
    bases = np.array([data.oMi[f.joint_ids[0]].translation for f in hand.fingers])
    ids, gnames, fingers, radii, excluded = [], [], [], [], []
    f_ids, f_names, f_fingers, f_radii, unpaired = [], [], [], [], []
    for k, g in enumerate(gm.geometryObjects):
        # finger clearance: every geometry on a finger joint, the fingertip zone included (a tip
        # touching another finger is a collision); palm/base geometry belongs to no finger
        own = joint_finger.get(g.parentJoint)
        if own is None:
            unpaired.append(g.name)
        else:
            f_ids.append(k)
            f_names.append(g.name)
            f_fingers.append(own)
            f_radii.append(_origin_radius(g.geometry))
        # link clearance: the fingertip zone touches the object by design, so it is left out
        on_tip = g.parentFrame in tip_ids or model.frames[g.parentFrame].name in tip_names
        if (exclude is None and on_tip) or (exclude is not None and g.name in exclude):
            excluded.append(g.name)
            continue
        finger = own
        if finger is None and g.parentJoint == 0:
            finger = int(np.argmin(np.linalg.norm(bases - g.placement.translation, axis=1))) + 1
        ids.append(k)
        gnames.append(g.name)
        fingers.append(finger)
        radii.append(_origin_radius(g.geometry))
    pairs = tuple((a, b) for a in range(len(f_ids)) for b in range(a + 1, len(f_ids)) if f_fingers[a] != f_fingers[b])
    return _HandGeometry(hand, gm, tuple(ids), tuple(gnames), tuple(fingers), np.array(radii), tuple(excluded),
                         joint_finger, tuple(f_ids), tuple(f_names), tuple(f_fingers), np.array(f_radii), pairs,
                         tuple(unpaired))


def _origin_radius(geom) -> float:
    """Radius of the geometry's local AABB about its own origin (bounds how far a point of it moves)."""
    geom.computeLocalAABB()
    corners = np.array([[x, y, z] for x in (geom.aabb_local.min_[0], geom.aabb_local.max_[0])
                        for y in (geom.aabb_local.min_[1], geom.aabb_local.max_[1])
                        for z in (geom.aabb_local.min_[2], geom.aabb_local.max_[2])])
    return float(np.max(np.linalg.norm(corners, axis=1)))


# ------------------------------------------------------------------ kinematics pass
@dataclass
class _Kinematics:
    tips_palm: np.ndarray          # (T, F, 3)
    tips_obj: np.ndarray           # (T, F, 3)
    sigma: np.ndarray              # (T, F)
    geom_R: np.ndarray             # (T, G, 3, 3)  geometry in the object frame
    geom_t: np.ndarray             # (T, G, 3)
    finger_R: np.ndarray | None = None   # (T, Gf, 3, 3)  finger geometry in the palm frame
    finger_t: np.ndarray | None = None   # (T, Gf, 3)


def _kinematics(plan, hg: _HandGeometry, with_geometry: bool, with_fingers: bool = False) -> _Kinematics:
    import pinocchio as pin

    hand = hg.hand
    model = hand.model
    data = model.createData()
    gdata = pin.GeometryData(hg.geom_model)
    T, F, G = plan.n_samples, plan.n_fingers, len(hg.geom_ids)
    R_po, p_po = plan.object_rotation, plan.object_position
    tips = np.empty((T, F, 3))
    jacs = [np.empty((T, 3, f.n_joints)) for f in hand.fingers]
    # one placement update per sample serves both clearance checks: read each geometry once, palm frame
    used = sorted(set(hg.geom_ids if with_geometry else ()) | set(hg.finger_geom_ids if with_fingers else ()))
    col = {gid: c for c, gid in enumerate(used)}
    PR = np.empty((T, len(used), 3, 3))
    Pt = np.empty((T, len(used), 3))
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    fids = [f.frame_id for f in hand.fingers]
    idx_v = [f.idx_v for f in hand.fingers]
    for k in range(T):
        q = plan.q[k]
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for i, fid in enumerate(fids):
            tips[k, i] = data.oMf[fid].translation
            jacs[i][k] = pin.getFrameJacobian(model, data, fid, LWA)[:3, idx_v[i]]
        if used:
            pin.updateGeometryPlacements(model, data, hg.geom_model, gdata)
            for c, gid in enumerate(used):
                M = gdata.oMg[gid]
                PR[k, c] = M.rotation
                Pt[k, c] = M.translation
    tips_obj = np.einsum("tji,tfj->tfi", R_po, tips - p_po[:, None, :])
    sigma = np.column_stack([np.linalg.svd(J, compute_uv=False)[:, -1] for J in jacs])
    if with_geometry:
        # geometry placements in the object frame: R_o^T R_g, R_o^T (t_g - p_o)
        lc = [col[gid] for gid in hg.geom_ids]
        gR = np.einsum("tji,tgjk->tgik", R_po, PR[:, lc])
        gt = np.einsum("tji,tgj->tgi", R_po, Pt[:, lc] - p_po[:, None, :])
    else:
        gR, gt = np.empty((T, G, 3, 3)), np.empty((T, G, 3))
    fR = ft = None
    if with_fingers:
        fc = [col[gid] for gid in hg.finger_geom_ids]
        fR, ft = PR[:, fc], Pt[:, fc]
    return _Kinematics(tips, tips_obj, sigma, gR, gt, fR, ft)


# ------------------------------------------------------------- projection / distance
def _project(surface, pts: np.ndarray, guess: np.ndarray, vertices: np.ndarray,
             max_iter: int = 40) -> np.ndarray:
    """Fitted coordinates (N, 3) of object-frame points (N, 3): vectorised Newton along the normal.

    ``guess`` (N, 3) only seeds Newton's method.  A result is accepted only if it
    converged, the sign of z agrees with the surface's inside test and |z| does not
    exceed the distance to the nearest mesh vertex (vertices lie on the surface, so that
    distance bounds the distance to the surface): otherwise the point is projected
    again by :meth:`Surface.project` from its own grid start.
    """
    from scipy.spatial import cKDTree

    N = pts.shape[0]
    if N == 0:
        return np.zeros((0, 3))
    lim = math.pi / 2 - 1e-3
    x = np.array(guess, dtype=float)
    bad_guess = ~np.all(np.isfinite(x), axis=1)
    x[bad_guess] = 0.0
    x[:, 0] = np.clip(x[:, 0], -lim, lim)
    scale = np.maximum(1.0, np.linalg.norm(pts, axis=1))
    done = np.zeros(N, dtype=bool)
    for _ in range(max_iter):
        act = ~done
        if not np.any(act):
            break
        xa = x[act]
        r = surface.offset_point(xa) - pts[act]
        conv = np.linalg.norm(r, axis=1) <= 1e-12 * scale[act]
        idx = np.flatnonzero(act)
        done[idx[conv]] = True
        if np.all(conv):
            break
        keep = ~conv
        J = surface.offset_jacobian(xa[keep])
        try:
            step = np.linalg.solve(J, -r[keep][..., None])[..., 0]
        except np.linalg.LinAlgError:
            break  # a singular Jacobian somewhere: the fallback below handles unconverged points
        t = np.ones(step.shape[0])
        big = (np.abs(step[:, 0]) > 0.5) | (np.abs(step[:, 1]) > 1.0)
        t[big] = np.minimum(0.5 / np.maximum(np.abs(step[big, 0]), 1e-300),
                            1.0 / np.maximum(np.abs(step[big, 1]), 1e-300)).clip(max=1.0)
        xn = xa[keep] + t[:, None] * step
        xn[:, 0] = np.clip(xn[:, 0], -lim, lim)
        x[idx[keep]] = xn
    # one more Newton step everywhere: the loop stops at a 1e-12 residual, this takes z to round-off
    if np.any(done):
        xd = x[done]
        r = surface.offset_point(xd) - pts[done]
        J = surface.offset_jacobian(xd)
        try:
            x[done] = xd - np.linalg.solve(J, r[..., None])[..., 0]
        except np.linalg.LinAlgError:
            pass
    d_nn, _ = cKDTree(vertices).query(pts)
    inside = np.asarray(surface.is_inside(pts))
    # the inside test is meaningless within round-off of the surface (contacts sit at |z| ~ 1e-16)
    sign_ok = (np.abs(x[:, 2]) <= 1e-9) | ((x[:, 2] < 0) == inside)
    ok = done & sign_ok & (np.abs(x[:, 2]) <= d_nn + 1e-9)
    for k in np.flatnonzero(~ok):
        try:
            x[k] = surface.project(pts[k])
        except SurfaceSingularityError:
            # the foot of the normal is a pole: the distance is the distance to the pole
            poles = surface.point(np.array([-math.pi / 2, math.pi / 2]), np.zeros(2))
            d = np.linalg.norm(poles - pts[k], axis=1)
            j = int(np.argmin(d))
            x[k] = (-math.pi / 2 if j == 0 else math.pi / 2, 0.0, (-1.0 if inside[k] else 1.0) * d[j])
        except ProjectionError as err:
            raise ProjectionError(f"cannot project the fingertip point {pts[k]} onto the surface: {err}") from err
    x[:, 1] = np.mod(x[:, 1] + math.pi, 2 * math.pi) - math.pi
    return x


def _rotation_angles(R: np.ndarray) -> np.ndarray:
    """Rotation angles [rad] of rotation matrices (..., 3, 3)."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


# ------------------------------------------------------------------ force closure
def grasp_wrenches(points_obj, normals_obj, friction: float, *, n_edges: int = DEFAULT_CONE_EDGES,
                   torque_scale: float = 1.0) -> np.ndarray:
    r"""Primitive wrenches (F * m, 6) of point contacts with linearised Coulomb friction.

    At contact i (object-frame point :math:`p_i`, outward normal :math:`n_i`) the
    cone edges are :math:`f_{ij} = -n_i + \mu(\cos\theta_j t_1 + \sin\theta_j t_2)`,
    :math:`\theta_j = 2\pi j / m`: unit normal force, edges on the true cone, so the
    polyhedral cone is *inscribed* (an inner approximation: force closure of the
    linearised model implies force closure of the true cone).  The wrench is
    :math:`(f_{ij},\ p_i \times f_{ij} / L)` with torques about the object origin scaled
    by the characteristic length ``torque_scale`` L.  With ``friction == 0`` each contact
    contributes its normal only (one wrench).

    Parameters
    ----------
    points_obj, normals_obj : array_like, shape (F, 3)
    friction : float, Coulomb coefficient mu >= 0.
    n_edges : int, m >= 3.
    torque_scale : float, L > 0 [length].
    """
    P = np.asarray(points_obj, dtype=float).reshape(-1, 3)
    Nrm = np.asarray(normals_obj, dtype=float).reshape(-1, 3)
    if P.shape != Nrm.shape:
        raise InvalidInputError(f"points {P.shape} and normals {Nrm.shape} must have the same shape (F, 3)")
    if not (math.isfinite(friction) and friction >= 0):
        raise InvalidInputError(f"friction coefficient must be finite and >= 0, got {friction}")
    if n_edges < 3:
        raise InvalidInputError(f"a linearised friction cone needs at least 3 edges, got {n_edges}")
    if not (math.isfinite(torque_scale) and torque_scale > 0):
        raise InvalidInputError(f"torque scale must be finite and > 0, got {torque_scale}")
    out = []
    th = 2 * math.pi * np.arange(n_edges) / n_edges
    for p, n in zip(P, Nrm):
        n = n / np.linalg.norm(n)
        ref = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        t1 = np.cross(n, ref)
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        if friction == 0:
            f = -n[None, :]
        else:
            f = -n[None, :] + friction * (np.cos(th)[:, None] * t1 + np.sin(th)[:, None] * t2)
        out.append(np.hstack([f, np.cross(p, f) / torque_scale]))
    return np.vstack(out) if out else np.zeros((0, 6))


def force_closure_quality(wrenches) -> float:
    r"""Radius of the largest origin-centred ball inside the convex hull of ``wrenches`` (W, 6).

    This is the Ferrari-Canny :math:`\epsilon` (normal forces summing to at most 1)
    when the wrenches are those of :func:`grasp_wrenches`.  Positive iff the origin is
    strictly inside the hull (force closure); negative (minus the distance to the hull)
    when outside; 0 when the hull is not full-dimensional (fewer than 7 affinely
    independent wrenches: no force closure).
    """
    from scipy.spatial import ConvexHull, QhullError

    W = np.asarray(wrenches, dtype=float)
    if W.ndim != 2 or W.shape[1] != 6:
        raise InvalidInputError(f"wrenches must have shape (W, 6), got {W.shape}")
    if W.shape[0] < 7 or np.linalg.matrix_rank(W - W.mean(axis=0), tol=1e-10) < 6:
        return 0.0
    try:
        hull = ConvexHull(W)
    except QhullError:
        return 0.0
    # facets: a . x + b <= 0 inside, |a| = 1; distance of the origin to facet = -b
    return float(-np.max(hull.equations[:, -1]))


def _stance_label(fingers: Sequence[int]) -> str:
    return "S_" + "".join(str(i) for i in fingers) if fingers else "S_none"


# -------------------------------------------------------------------------- the checks
def _num(x, what: str, *, min_value: float | None = None, positive: bool = False) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"{what} must be a number, got {x!r}") from err
    if not math.isfinite(v):
        raise InvalidInputError(f"{what} must be finite, got {v}")
    if positive and not v > 0:
        raise InvalidInputError(f"{what} must be > 0, got {v}")
    if min_value is not None and v < min_value:
        raise InvalidInputError(f"{what} must be >= {min_value:g}, got {v}")
    return v


def _resolve_options(plan, given: dict) -> tuple[dict, list[str]]:
    """Thresholds: the caller's value, else ``plan.task["check_options"]``, else the default."""
    rec = plan.task.get(PLAN_CHECK_OPTIONS) if isinstance(plan.task, dict) else None
    if rec is None:
        rec = {}
    if not isinstance(rec, dict):
        raise PlanFormatError(f"plan field task.{PLAN_CHECK_OPTIONS} must be an object of thresholds, "
                              f"got {type(rec).__name__}")
    unknown = sorted(set(rec) - set(DEFAULT_CHECK_OPTIONS))
    if unknown:
        raise PlanFormatError(f"plan field task.{PLAN_CHECK_OPTIONS} has unknown keys {unknown}; "
                              f"allowed: {', '.join(DEFAULT_CHECK_OPTIONS)}")
    out, from_plan = {}, []
    for k, v in given.items():
        if v is not None:
            out[k] = v
        elif k in rec:
            out[k] = rec[k]
            from_plan.append(k)
        else:
            out[k] = DEFAULT_CHECK_OPTIONS[k]
    return out, from_plan


def _validate_plan(plan, hand) -> None:
    if plan.q.shape[1] != hand.nq:
        raise PlanFormatError(f"plan q has {plan.q.shape[1]} columns; the hand in hand_urdf has nq = {hand.nq}")
    R = plan.object_rotation
    err = np.abs(np.einsum("tji,tjk->tik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > _ROTATION_TOL) | (det < 0))
    if bad.size:
        k = int(bad[0])
        raise PlanFormatError(f"plan object_rotation[{k}] (t = {plan.times[k]:.6g} s) is not a rotation "
                              f"(|R^T R - I| = {err[k]:.1e}, det = {det[k]:.3f}); allowed: orthonormal, det +1, "
                              f"to {_ROTATION_TOL:g}")


def _argworst(values: np.ndarray, sense: str) -> tuple[int, ...] | None:
    """Index tuple of the worst finite entry (min for '>=', max for '<='); None if none."""
    v = np.where(np.isfinite(values), values, np.inf if sense == ">=" else -np.inf)
    if not np.any(np.isfinite(values)):
        return None
    flat = int(np.argmin(v) if sense == ">=" else np.argmax(v))
    return tuple(int(i) for i in np.unravel_index(flat, values.shape))


def _per_finger(values: np.ndarray, sense: str) -> dict[str, float | None]:
    """Worst per finger (column) of a (T, F) array, NaN ignored."""
    out = {}
    for i in range(values.shape[1]):
        col = values[:, i]
        col = col[np.isfinite(col)]
        out[str(i + 1)] = None if col.size == 0 else float(col.min() if sense == ">=" else col.max())
    return out


def _result(name, values, sense, threshold, unit, times, *, detail_fn=None, extra=None,
            empty_detail="nothing to check") -> CheckResult:
    """A CheckResult from a (T, F) array of values (NaN where the check does not concern the entry)."""
    extra = dict(extra or {})
    extra.setdefault("per_finger", _per_finger(values, sense))
    at = _argworst(values, sense)
    if at is None:
        return CheckResult(name, True, None, None, None, threshold, sense, unit, empty_detail, True, extra)
    k, i = at
    w = float(values[k, i])
    ok = w >= threshold if sense == ">=" else w <= threshold
    detail = detail_fn(k, i, w) if detail_fn else ""
    return CheckResult(name, bool(ok), w, float(times[k]), i + 1, threshold, sense, unit, detail, True, extra, k)


def check_plan(
    plan,
    *,
    friction: float | None = None,
    sigma_min_threshold: float | None = None,
    joint_margin_threshold: float | None = None,
    drift_tol: float | None = None,
    surface_tol: float | None = None,
    free_tip_threshold: float | None = None,
    quadrant_threshold: float | None = None,
    clearance_threshold: float | None = None,
    finger_clearance_threshold: float | None = None,
    force_closure_threshold: float | None = None,
    quadrants: str | QuadrantPolicy | Callable | None = "auto",
    mesh_resolution: tuple[int, int] = DEFAULT_MESH_RESOLUTION,
    cone_edges: int = DEFAULT_CONE_EDGES,
    exclude_geometries: Sequence[str] | None = None,
    checks: Sequence[str] | None = None,
) -> CheckReport:
    r"""Run the checks on ``plan`` (see the module docstring and ``docs/checks.md``).

    Every threshold left at ``None`` takes the plan's recommendation
    (``plan.task["check_options"]``, see :data:`PLAN_CHECK_OPTIONS`) if it has one,
    else the default of :data:`DEFAULT_CHECK_OPTIONS` (in brackets below); a value
    given here always wins.  ``report.parameters["from_plan"]`` names the options
    taken from the plan.

    Parameters
    ----------
    plan : Plan
    friction : float
        Coulomb friction coefficient mu >= 0 of the fingertip contacts (force closure) [0.5].
    sigma_min_threshold : float
        Lowest acceptable smallest singular value of a finger's linear Jacobian, length/rad [0.05:
        the paper's hand, unit links; the Allegro hand is in metres].
    joint_margin_threshold : float
        Lowest acceptable distance to a joint limit, rad [0].
    drift_tol, surface_tol : float
        Largest acceptable contact drift in the object frame, and distance of a contact
        from the surface, length [1e-6 each].
    free_tip_threshold, quadrant_threshold, clearance_threshold : float
        Lowest acceptable free-fingertip signed distance, quadrant margin and link
        clearance, length [0 each].
    finger_clearance_threshold : float
        Lowest acceptable distance between the collision geometries of two different
        fingers, length [0: no finger-finger penetration].
    force_closure_threshold : float
        Lowest acceptable Ferrari-Canny quality [1e-6: keeps "strictly inside" away
        from qhull round-off, ~1e-13 on these hulls].
    quadrants : {"auto", "paper", "none"}, None, policy or callable
        Workspace policy: ``"auto"`` applies the paper's quadrants to the paper's hand
        (``plan.hand_name == "paper"``) and skips the check otherwise; a policy object
        with ``region_margin(tips_palm)`` (..., F, 3) -> (..., F) (positive inside, NaN
        for unconstrained fingers) or such a callable.  None/"none": not applicable.
    mesh_resolution : (n_u, n_v)
        Resolution of the surface mesh whose convex hull coal measures against.
    cone_edges : int
        Edges of the inscribed linearised friction cones.
    exclude_geometries : sequence of str, optional
        Collision geometries left out of link clearance.  Default: those attached to
        a fingertip frame (the tip touches the object by design).  Finger clearance
        is not affected: it pairs every geometry on a finger joint, fingertip
        geometry included (a tip touching another finger is a collision).
    checks : sequence of str, optional
        Run only these checks (names from :data:`CHECK_NAMES`); the others are
        reported as not applicable.

    Returns
    -------
    CheckReport

    Raises
    ------
    PlanFormatError
        If the plan does not fit its own hand (q columns vs nq, not a rotation, ...).
    InvalidInputError
        On a bad parameter (non-finite or negative friction, unknown check name, ...).
    """
    t_all = time.perf_counter()
    given = {"friction": friction, "sigma_min_threshold": sigma_min_threshold,
             "joint_margin_threshold": joint_margin_threshold, "drift_tol": drift_tol, "surface_tol": surface_tol,
             "free_tip_threshold": free_tip_threshold, "quadrant_threshold": quadrant_threshold,
             "clearance_threshold": clearance_threshold, "finger_clearance_threshold": finger_clearance_threshold,
             "force_closure_threshold": force_closure_threshold}
    opts, from_plan = _resolve_options(plan, given)
    (friction, sigma_min_threshold, joint_margin_threshold, drift_tol, surface_tol, free_tip_threshold,
     quadrant_threshold, clearance_threshold, finger_clearance_threshold,
     force_closure_threshold) = (opts[k] for k in given)
    friction = _num(friction, "friction coefficient", min_value=0.0)
    sigma_min_threshold = _num(sigma_min_threshold, "sigma_min threshold", min_value=0.0)
    joint_margin_threshold = _num(joint_margin_threshold, "joint margin threshold")
    drift_tol = _num(drift_tol, "contact drift tolerance", positive=True)
    surface_tol = _num(surface_tol, "contact surface tolerance", positive=True)
    free_tip_threshold = _num(free_tip_threshold, "free fingertip threshold")
    quadrant_threshold = _num(quadrant_threshold, "quadrant threshold")
    clearance_threshold = _num(clearance_threshold, "clearance threshold")
    finger_clearance_threshold = _num(finger_clearance_threshold, "finger clearance threshold")
    force_closure_threshold = _num(force_closure_threshold, "force closure threshold")
    try:
        n_u, n_v = (int(x) for x in mesh_resolution)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"mesh_resolution must be two integers (n_u, n_v), got {mesh_resolution!r}") from err
    if n_u < 4 or n_v < 8:
        raise InvalidInputError(f"mesh_resolution must be at least (4, 8), got {(n_u, n_v)}")
    cone_edges = int(cone_edges)
    wanted = set(CHECK_NAMES if checks is None else checks)
    unknown = sorted(wanted - set(CHECK_NAMES))
    if unknown:
        raise InvalidInputError(f"unknown checks {unknown}; allowed: {', '.join(CHECK_NAMES)}")
    policy, policy_name = _resolve_policy(quadrants, plan)

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    try:
        surface = plan.surface_object()
    except StratoptError:
        raise
    except (TypeError, ValueError) as err:
        raise PlanFormatError(f"plan field 'surface' is malformed ({err}); expected "
                              "{'kind': 'egg' | 'sphere' | 'ellipsoid', 'params': {name: number}}") from err
    hg = _hand_geometry(plan.hand_urdf, tuple(plan.fingertip_frames), plan.hand_name, tuple(plan.package_dirs),
                        None if exclude_geometries is None else tuple(exclude_geometries))
    hand = hg.hand
    _validate_plan(plan, hand)
    need_geom = "link_clearance" in wanted
    kin = _kinematics(plan, hg, need_geom, "finger_clearance" in wanted)
    timings["kinematics"] = time.perf_counter() - t0

    T, F = plan.n_samples, plan.n_fingers
    times = plan.times
    contact = np.asarray(plan.in_contact, dtype=bool)
    hull = None
    if need_geom or wanted & {"contact_on_surface", "free_tip_outside", "force_closure"}:
        t0 = time.perf_counter()
        hull = _object_hull((surface.kind, json.dumps(surface.params(), sort_keys=True)), n_u, n_v)
        timings["mesh"] = time.perf_counter() - t0

    # signed distances of every fingertip centre to the physical surface (object frame), Newton
    # from plan.fitted (whose z is the gap above the surface offset by the tip radius rho)
    rho = float(plan.tip_radius)
    uvz = gap = None
    if wanted & {"contact_on_surface", "free_tip_outside", "force_closure"}:
        t0 = time.perf_counter()
        guess = plan.fitted.reshape(-1, 3) + np.array([0.0, 0.0, rho])
        uvz = _project(surface, kin.tips_obj.reshape(-1, 3), guess, hull.vertices).reshape(T, F, 3)
        gap = uvz[..., 2] - rho  # distance between the fingertip sphere and the object
        timings["projection"] = time.perf_counter() - t0

    results: dict[str, CheckResult] = {}

    def na(name, unit, sense, thr, why):
        return CheckResult(name, True, None, None, None, thr, sense, unit, why, False, {})

    # ---- contact drift
    if "contact_drift" in wanted:
        t0 = time.perf_counter()
        drift = np.full((T, F), np.nan)
        interval_of = np.full((T, F), -1, dtype=int)
        for i in range(F):
            for a, b in plan.contact_intervals(i + 1):
                drift[a:b + 1, i] = np.linalg.norm(kin.tips_obj[a:b + 1, i] - kin.tips_obj[a, i], axis=1)
                interval_of[a:b + 1, i] = a

        def d_drift(k, i, w):
            a = interval_of[k, i]
            return f"finger {i + 1} moved {w:.3g} in the object frame since its contact began at t = {times[a]:.3f} s"

        results["contact_drift"] = _result("contact_drift", drift, "<=", drift_tol, "length", times,
                                           detail_fn=d_drift, empty_detail="no finger is ever in contact")
        timings["contact_drift"] = time.perf_counter() - t0

    # ---- contact on surface
    if "contact_on_surface" in wanted:
        vals = np.where(contact, np.abs(gap), np.nan)

        def d_surf(k, i, w):
            return (f"finger {i + 1} is in contact but {'inside' if gap[k, i] < 0 else 'above'} the surface by "
                    f"{w:.3g} at (u, v) = ({uvz[k, i, 0]:.4f}, {uvz[k, i, 1]:.4f})")

        results["contact_on_surface"] = _result("contact_on_surface", vals, "<=", surface_tol, "length", times,
                                                detail_fn=d_surf, empty_detail="no finger is ever in contact")

    # ---- free fingertips outside
    if "free_tip_outside" in wanted:
        vals = np.where(~contact, gap, np.nan)

        def d_free(k, i, w):
            where = "inside" if w < 0 else "outside"
            return f"free fingertip {i + 1} is {where} the object, signed distance {w:.3g}"

        results["free_tip_outside"] = _result("free_tip_outside", vals, ">=", free_tip_threshold, "length", times,
                                              detail_fn=d_free, empty_detail="no free fingertip in the plan")

    # ---- quadrants
    if "quadrant" in wanted:
        if policy is None:
            results["quadrant"] = na("quadrant", "length", ">=", quadrant_threshold, policy_name)
        else:
            m = np.asarray(policy(kin.tips_palm), dtype=float)
            if m.shape != (T, F):
                raise InvalidInputError(f"quadrant policy {policy_name!r} returned shape {m.shape}; expected {(T, F)}")

            def d_quad(k, i, w):
                x, y = kin.tips_palm[k, i, :2]
                return f"{policy_name} policy: fingertip {i + 1} at palm (x, y) = ({x:.4f}, {y:.4f}), margin {w:.3g}"

            results["quadrant"] = _result("quadrant", m, ">=", quadrant_threshold, "length", times, detail_fn=d_quad,
                                          extra={"policy": policy_name})

    # ---- sigma_min
    if "sigma_min" in wanted:
        def d_sig(k, i, w):
            qi = plan.q[k, hand.fingers[i].idx_q]
            return f"finger {i + 1} at q = [{', '.join(f'{x:.4f}' for x in qi)}] rad"

        results["sigma_min"] = _result("sigma_min", kin.sigma, ">=", sigma_min_threshold, "length/rad", times,
                                       detail_fn=d_sig)

    # ---- joint limits
    if "joint_limits" in wanted:
        marg = np.minimum(plan.q - hand.lower, hand.upper - plan.q)  # (T, nq)
        per = np.full((T, F), np.nan)
        which = np.zeros((T, F), dtype=int)
        for i, f in enumerate(hand.fingers):
            sub = marg[:, f.idx_q]
            per[:, i] = sub.min(axis=1)
            which[:, i] = f.idx_q[np.argmin(sub, axis=1)]
        names = {int(hand.model.joints[j].idx_q): hand.model.names[j] for j in range(1, hand.model.njoints)}

        def d_lim(k, i, w):
            j = int(which[k, i])
            lo, hi = hand.lower[j], hand.upper[j]
            return f"joint {names.get(j, j)} at {plan.q[k, j]:.4f} rad, limits [{lo:.4f}, {hi:.4f}]"

        results["joint_limits"] = _result("joint_limits", per, ">=", joint_margin_threshold, "rad", times,
                                          detail_fn=d_lim)

    # ---- link clearance
    if "link_clearance" in wanted:
        t0 = time.perf_counter()
        results["link_clearance"] = _link_clearance(kin, hg, hull, times, F, clearance_threshold)
        timings["link_clearance"] = time.perf_counter() - t0

    # ---- finger clearance
    if "finger_clearance" in wanted:
        t0 = time.perf_counter()
        results["finger_clearance"] = _finger_clearance(kin, hg, times, finger_clearance_threshold)
        timings["finger_clearance"] = time.perf_counter() - t0

    # ---- force closure
    if "force_closure" in wanted:
        t0 = time.perf_counter()
        results["force_closure"] = _force_closure(plan, surface, kin, uvz, contact, friction, cone_edges,
                                                  force_closure_threshold, rho)
        timings["force_closure"] = time.perf_counter() - t0

    units = {"contact_drift": ("length", "<=", drift_tol), "contact_on_surface": ("length", "<=", surface_tol),
             "free_tip_outside": ("length", ">=", free_tip_threshold),
             "quadrant": ("length", ">=", quadrant_threshold),
             "sigma_min": ("length/rad", ">=", sigma_min_threshold),
             "joint_limits": ("rad", ">=", joint_margin_threshold),
             "link_clearance": ("length", ">=", clearance_threshold),
             "finger_clearance": ("length", ">=", finger_clearance_threshold),
             "force_closure": ("1", ">=", force_closure_threshold)}
    ordered = []
    for name in CHECK_NAMES:
        if name in results:
            ordered.append(results[name])
        else:
            u, s, thr = units[name]
            ordered.append(na(name, u, s, thr, "not run (not selected)"))
    timings["total"] = time.perf_counter() - t_all
    params = {
        "friction": friction, "sigma_min_threshold": sigma_min_threshold,
        "joint_margin_threshold": joint_margin_threshold, "drift_tol": drift_tol, "surface_tol": surface_tol,
        "free_tip_threshold": free_tip_threshold, "quadrant_threshold": quadrant_threshold,
        "clearance_threshold": clearance_threshold, "finger_clearance_threshold": finger_clearance_threshold,
        "force_closure_threshold": force_closure_threshold, "quadrants": policy_name, "mesh_resolution": [n_u, n_v], "cone_edges": cone_edges,
        "excluded_geometries": list(hg.excluded), "tip_radius": rho, "from_plan": from_plan,
    }
    return CheckReport(tuple(ordered), params, timings, T)


def _link_clearance(kin: _Kinematics, hg: _HandGeometry, hull: _ObjectHull, times, F: int,
                    threshold: float) -> CheckResult:
    """coal distance (signed: EPA depth when penetrating) of every collision geometry to the hull."""
    import coal

    T, G = kin.geom_t.shape[:2]
    if G == 0:
        return CheckResult("link_clearance", True, None, None, None, threshold, ">=", "length",
                           "the URDF has no collision geometry to check", True, {})
    req = coal.DistanceRequest()
    res = coal.DistanceResult()
    eye = coal.Transform3s()
    dist = np.empty((T, G))
    for j, gid in enumerate(hg.geom_ids):
        fn = coal.ComputeDistance(hg.geom_model.geometryObjects[gid].geometry, hull.convex)
        Rj, tj = kin.geom_R[:, j], kin.geom_t[:, j]
        for k in range(T):
            res.clear()
            dist[k, j] = fn(coal.Transform3s(Rj[k], tj[k]), eye, req, res)
    # the hull lies inside the surface, by at most mesh_error: subtract it (a lower bound on the clearance)
    clear = dist - hull.mesh_error
    k, j = np.unravel_index(int(np.argmin(clear)), clear.shape)
    w = float(clear[k, j])
    # first-order bound on what happens between samples: a geometry point moves (relative to the
    # object) at most |dt| + angle * radius from one sample to the next, so half of that is the
    # most the clearance can dip below the nearer sample's value along a constant-velocity motion.
    if T > 1:
        step = (np.linalg.norm(np.diff(kin.geom_t, axis=0), axis=2)
                + _rotation_angles(np.einsum("tgji,tgjk->tgik", kin.geom_R[:-1], kin.geom_R[1:])) * hg.geom_radius)
        half_step = float(step.max()) / 2
    else:
        half_step = 0.0
    per_finger: dict[str, float | None] = {}
    for i in range(1, F + 1):
        cols = [c for c, f in enumerate(hg.geom_finger) if f == i]
        per_finger[str(i)] = float(clear[:, cols].min()) if cols else None
    per_geom = {name: float(clear[:, c].min()) for c, name in enumerate(hg.geom_names)}
    name = hg.geom_names[j]
    finger = hg.geom_finger[j]
    kind = "palm mount near finger" if hg.geom_model.geometryObjects[hg.geom_ids[j]].parentJoint == 0 else "finger"
    state = "penetrates the object by" if w < 0 else "is clear of the object by"
    detail = (f"{name} ({kind} {finger}) {state} {abs(w):.3g} (mesh {hull.resolution[0]}x{hull.resolution[1]}, "
              f"error {hull.mesh_error:.2g} subtracted; between samples up to {half_step:.2g} lower)")
    extra = {"per_finger": per_finger, "per_geometry": per_geom, "geometry": name,
             "mesh_error": hull.mesh_error, "mesh_resolution": list(hull.resolution),
             "max_half_step": half_step, "excluded_geometries": list(hg.excluded),
             "n_queries": int(T * G)}
    return CheckResult("link_clearance", bool(w >= threshold), w, float(times[k]), finger, threshold, ">=", "length",
                       detail, True, extra, int(k))


def _finger_clearance(kin: _Kinematics, hg: _HandGeometry, times, threshold: float) -> CheckResult:
    """coal distance (signed: EPA depth when penetrating) of every pair of geometries on different fingers.

    Every pair at every sample: the check is cheap (below a microsecond per query, ~0.1 s
    for the 977-sample default plan with 150 pairs), so there is no broad phase to get
    wrong.  The placements are those of the kinematics pass (palm frame: a distance
    between two hand geometries does not depend on the object).
    """
    import coal

    pairs = hg.finger_pairs
    name = "finger_clearance"
    if not pairs:
        why = ("the URDF has no collision geometry on two different fingers"
               + (f" (geometry on no finger: {', '.join(hg.unpaired)})" if hg.unpaired else ""))
        return CheckResult(name, True, None, None, None, threshold, ">=", "length", why, False,
                           {"n_pairs": 0, "unpaired_geometries": list(hg.unpaired)})
    T, Gf = kin.finger_t.shape[:2]
    objs = hg.geom_model.geometryObjects
    geoms = [objs[gid].geometry for gid in hg.finger_geom_ids]
    fns = [coal.ComputeDistance(geoms[a], geoms[b]) for a, b in pairs]
    req = coal.DistanceRequest()
    req.gjk_tolerance = _FINGER_COAL_TOLERANCE
    req.epa_tolerance = _FINGER_COAL_TOLERANCE
    res = coal.DistanceResult()
    dist = np.empty((T, len(pairs)))
    for k in range(T):
        M = [coal.Transform3s(kin.finger_R[k, j], kin.finger_t[k, j]) for j in range(Gf)]
        row = dist[k]
        for p, ((a, b), fn) in enumerate(zip(pairs, fns)):
            res.clear()
            row[p] = fn(M[a], M[b], req, res)
    k, p = np.unravel_index(int(np.argmin(dist)), dist.shape)
    w = float(dist[k, p])
    a, b = pairs[p]
    if hg.finger_geom_finger[a] > hg.finger_geom_finger[b]:
        a, b = b, a
    fa, fb = hg.finger_geom_finger[a], hg.finger_geom_finger[b]
    na, nb = hg.finger_geom_names[a], hg.finger_geom_names[b]
    # between samples: a point of geometry g moves at most |dt_g| + angle_g * r_g (palm frame) from
    # one sample to the next, so a pair's distance can dip below the nearer sample's value by at
    # most half the sum of the two steps along a constant-velocity motion (reported, not added).
    if T > 1:
        step = (np.linalg.norm(np.diff(kin.finger_t, axis=0), axis=2)
                + _rotation_angles(np.einsum("tgji,tgjk->tgik", kin.finger_R[:-1], kin.finger_R[1:]))
                * hg.finger_geom_radius)
        ia, ib = np.array(pairs).T
        half_step = float((step[:, ia] + step[:, ib]).max()) / 2
    else:
        half_step = 0.0
    fingers = sorted(set(hg.finger_geom_finger))
    per_pair: dict[str, float] = {}
    for i in fingers:
        for j in fingers:
            if i < j:
                cols = [c for c, (x, y) in enumerate(pairs) if {hg.finger_geom_finger[x], hg.finger_geom_finger[y]} == {i, j}]
                per_pair[f"{i}-{j}"] = float(dist[:, cols].min())
    per_finger = {str(i): min(v for key, v in per_pair.items() if str(i) in key.split("-")) for i in fingers}
    state = "overlap by" if w < 0 else "are apart by"
    detail = (f"{na} (finger {fa}) and {nb} (finger {fb}) {state} {abs(w):.4g} (coal, {len(pairs)} geometry pairs "
              f"on different fingers; between samples up to {half_step:.2g} lower)")
    extra = {"fingers": [int(fa), int(fb)], "geometries": [na, nb], "per_finger": per_finger,
             "per_finger_pair": per_pair, "max_half_step": half_step, "n_pairs": len(pairs),
             "n_queries": int(T * len(pairs)), "unpaired_geometries": list(hg.unpaired)}
    return CheckResult(name, bool(w >= threshold), w, float(times[k]), int(fa), threshold, ">=", "length",
                       detail, True, extra, int(k))


def _force_closure(plan, surface, kin: _Kinematics, uvz, contact, friction: float, cone_edges: int,
                   threshold: float, rho: float = 0.0) -> CheckResult:
    """Force closure of every stance (fingers in contact + their contact points) that occurs.

    With a fingertip radius ``rho`` > 0 the contact point is the foot of the normal,
    the fingertip centre minus ``rho`` along the outward normal of the physical surface.
    """
    T, F = contact.shape
    # a stance is fixed by which fingers touch and since when (the contact interval's start):
    # contacts are fixed in the object frame (contact_drift checks it), and force closure is
    # invariant under a rigid motion of the whole grasp, so one evaluation per stance suffices.
    start = np.full((T, F), -1, dtype=int)
    for i in range(F):
        for a, b in plan.contact_intervals(i + 1):
            start[a:b + 1, i] = a
    keys = [tuple(int(s) for s in start[k]) for k in range(T)]
    L = float(surface.bounding_radius)
    stances: list[dict] = []
    cache: dict[tuple, float] = {}
    k = 0
    while k < T:
        key = keys[k]
        k_end = k
        while k_end + 1 < T and keys[k_end + 1] == key:
            k_end += 1
        fingers = [i + 1 for i in range(F) if key[i] >= 0]
        if key not in cache:
            if fingers:
                pts = np.array([kin.tips_obj[key[i - 1], i - 1] for i in fingers])
                uv = np.array([uvz[key[i - 1], i - 1, :2] for i in fingers])
                try:
                    normals = surface.normal(uv[:, 0], uv[:, 1])
                except SurfaceSingularityError:
                    normals = pts / np.linalg.norm(pts, axis=1, keepdims=True)  # at a pole: the axis direction
                if rho > 0:
                    pts = pts - rho * normals
                W = grasp_wrenches(pts, normals, friction, n_edges=cone_edges, torque_scale=L)
                cache[key] = force_closure_quality(W)
            else:
                cache[key] = 0.0
        stances.append({"stance": _stance_label(fingers), "n_fingers": len(fingers), "t_start": float(plan.times[k]),
                        "t_end": float(plan.times[k_end]), "sample": k, "quality": cache[key]})
        k = k_end + 1
    worst = min(stances, key=lambda s: s["quality"])
    w = float(worst["quality"])
    n_distinct = len(cache)
    few = [s["stance"] for s in stances if s["n_fingers"] < 3]
    detail = (f"stance {worst['stance']} from t = {worst['t_start']:.3f} s, mu = {friction:g}, "
              f"{cone_edges}-edge inscribed cones; {n_distinct} distinct stances")
    if few:
        detail += f"; stances with < 3 fingers (never force closure): {', '.join(sorted(set(few)))}"
    extra = {"stances": stances, "friction": friction, "cone_edges": cone_edges, "torque_scale": L,
             "worst_stance": worst["stance"]}
    return CheckResult("force_closure", bool(w >= threshold), w, worst["t_start"], None, threshold, ">=", "1",
                       detail, True, extra, int(worst["sample"]))
