r"""Reorienting the object: fitted stratified (Algorithm 2) and fitted semi-stratified
(Algorithm 3) manipulation of [HLP]_, down to sampled joint trajectories.

Both methods split the task into subsegments (:func:`generate_subsegments`) and move
the object the same way (section 7: "the two methods result in the same object
motions"); they differ in the relocations.

**Fitted stratified** (Algorithm 2).  Per subsegment, Goodwine's planner
(:func:`stratopt.planning.plan_stratified`, Algorithm 1) runs on Σ_fitted
(:func:`stratopt.strata.models.fitted_system`) from :math:`x_I` to :math:`x_F` and
returns the flow sequence of eq. (35): ω_o flows about the palm axes in S_1234, then
for each finger a lift z_i, u_i, v_i and the lowering z_i — one fictitious input at a
time, fingers decoupled.  The orientation states of Σ_fitted are read as fixed-axis
XYZ angles relative to the subsegment's start (:mod:`stratopt.kinematics.so3`): the
ω flows applied x, y, z reach the target rotation exactly, although rotations about
fixed axes do not commute.

**Fitted semi-stratified** (Algorithm 3).  The object phase is the fitted stratified
plan with :math:`C_{inter} = C_{initial}` (object flows only, step 6), then fingers
1 → 4 are relocated one at a time (steps 8–11) to the policy's contacts, either along
three straight palm-frame segments (lift along the normal, a straight line at the
lift height, descend along the normal; ``relocation="straight"``) or at constant
distance from the surface (``relocation="constant-distance"``: lift, move (u, v)
together at height ``lift``, lower).

Joint trajectories come from :func:`stratopt.manipulation.trajectory.sample_phases`
(eqs. 29, 30, 32 with a Newton corrector).  With ``check=True`` (the default) the
plan is verified by :func:`stratopt.checks.check_plan` and an infeasible request
raises :class:`InfeasibleTaskError` naming the failing check, instead of returning a
bad plan.
"""

from __future__ import annotations

import math
import time
from functools import lru_cache


import numpy as np

from hand_models.surfaces import Egg, OffsetSurface, Surface
from stratopt.errors import InfeasibleTaskError, InvalidInputError, PlanningError
from stratopt.grasp import solve_grasp
from stratopt.kinematics.fitted_map import object2palm
from stratopt.kinematics.hand import Hand
from stratopt.kinematics.so3 import fixed_xyz_angles, rotation_angle_between
from stratopt.manipulation.policy import ContactPolicy, PaperQuadrantPolicy
from stratopt.manipulation.task import ReorientationTask, Subsegment, generate_subsegments
from stratopt.manipulation.trajectory import (
    FittedFingerMove,
    ObjectRotation,
    PalmLineMove,
    Phase,
    sample_phases,
)
from stratopt.plan import Plan

__all__ = ["METHODS", "RELOCATIONS", "plan_reorientation", "subsegment_flows"]

METHODS = ("fitted-stratified", "semi-stratified")

#: [rad] a finger whose reference contact (u, v) differs from its current one by at most this is not relocated.
RELOCATION_TOL = 1e-12
RELOCATIONS = ("straight", "constant-distance")


def _wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


def _fitted_state(p_o, angles, uvz) -> np.ndarray:
    return np.concatenate([np.asarray(p_o, dtype=float), np.asarray(angles, dtype=float), np.asarray(uvz).reshape(-1)])


@lru_cache(maxsize=8)
def _fitted_system(n_fingers: int):
    """Σ_fitted (eqs. 28, 31), built once per finger count."""
    from stratopt.strata.models import fitted_system

    return fitted_system(n_fingers)


def subsegment_flows(seg: Subsegment, n_fingers: int, p_object, *, lift: float, move_fingers: bool = True):
    """Algorithm 1 on Σ_fitted for one subsegment: the FlowSequence of eq. (35).

    The state is (p_o, XYZ angles of R R_start^T, (u_i, v_i, z_i)); :math:`x_I` has zero
    angles and the glued contacts, :math:`x_F` the angles of the subsegment's rotation
    and (if ``move_fingers``) the new contacts, with each :math:`v_i` unwrapped to the
    nearer copy.
    """
    from stratopt.planning.stratified import plan_stratified

    angles = fixed_xyz_angles(seg.R_end @ seg.R_start.T)
    uvz_I = np.array(seg.contacts_start, dtype=float)
    uvz_F = np.array(seg.contacts_end if move_fingers else seg.contacts_start, dtype=float)
    uvz_F[:, 1] = uvz_I[:, 1] + np.array([_wrap(b - a) for a, b in zip(uvz_I[:, 1], uvz_F[:, 1])])
    # a finger whose new contact is its current one up to round-off does not relocate (its
    # flows, and so its lift, have zero length): e.g. a contact on the rotation axis
    same = np.all(np.abs(uvz_F[:, :2] - uvz_I[:, :2]) <= RELOCATION_TOL, axis=1)
    uvz_F[same, :2] = uvz_I[same, :2]
    uvz_I[:, 2] = 0.0
    uvz_F[:, 2] = 0.0
    x_I = _fitted_state(p_object, np.zeros(3), uvz_I)
    x_F = _fitted_state(p_object, angles, uvz_F)
    return plan_stratified(_fitted_system(n_fingers), x_I, x_F, lift_height=lift), x_I, x_F


def _phases_from_flows(flows, seg_index: int) -> list[Phase]:
    """Map eq. (35)'s flows to trajectory phases (field names of :func:`fitted_system`)."""
    phases: list[Phase] = []
    for step in flows.steps:
        name, d = step.field_name, float(step.duration)
        if name.startswith("w_o"):
            phases.append(ObjectRotation(name, "object", seg_index, None, axis=int(name[-1]) - 1, angle=d))
        elif name.startswith("v_o"):
            if abs(d) > 1e-12:
                raise PlanningError(f"the object position is fixed in a reorientation, but the plan moves {name} by {d}")
        else:
            coord, finger = name.split("_")
            k = {"u": 0, "v": 1, "z": 2}[coord]
            delta = np.zeros(3)
            delta[k] = d
            kind = "lift" if (coord == "z" and d > 0) else "lower" if coord == "z" else "move"
            phases.append(FittedFingerMove(name, kind, seg_index, int(finger), delta=delta,
                                           ends_in_contact=kind == "lower"))
    return phases


def _semi_relocation(seg: Subsegment, finger: int, surface: Surface, p_o, lift: float, relocation: str) -> list[Phase]:
    """Steps 8–11 of Algorithm 3 for one finger: from its glued contact to the new one."""
    i = finger
    c0, c1 = np.array(seg.contacts_start[i - 1], dtype=float), np.array(seg.contacts_end[i - 1], dtype=float)
    c0[2] = c1[2] = 0.0
    c1[1] = c0[1] + _wrap(c1[1] - c0[1])
    label = f"relocate_{i}"
    if relocation == "constant-distance":
        return [
            FittedFingerMove(f"z_{i}", "lift", seg.index, i, delta=np.array([0.0, 0.0, lift])),
            FittedFingerMove(label, "move", seg.index, i, delta=np.array([c1[0] - c0[0], c1[1] - c0[1], 0.0])),
            FittedFingerMove(f"z_{i}", "lower", seg.index, i, delta=np.array([0.0, 0.0, -lift]), ends_in_contact=True),
        ]
    R = seg.R_end
    pts = object2palm(surface, R, p_o, np.array([c0, c0 + [0, 0, lift], c1 + [0, 0, lift], c1]))
    # the middle segment must not cut the object (section 6): sample it
    s = np.linspace(0.0, 1.0, 200)
    line = pts[1] + s[:, None] * (pts[2] - pts[1])
    inside = surface.implicit_value((line - p_o) @ R)
    if np.any(inside <= 0):
        raise InfeasibleTaskError(
            f"straight relocation of finger {i} in subsegment {seg.index}: the line at lift {lift} cuts the object; "
            "increase the lift or use relocation='constant-distance'"
        )
    c1_exact = c1.copy()
    return [
        PalmLineMove(label, "lift", seg.index, i, p_start=pts[0], p_end=pts[1]),
        PalmLineMove(label, "move", seg.index, i, p_start=pts[1], p_end=pts[2]),
        PalmLineMove(label, "lower", seg.index, i, p_start=pts[2], p_end=pts[3], ends_in_contact=True,
                     end_uvz=c1_exact),
    ]


def plan_reorientation(
    method: str = "fitted-stratified",
    task: ReorientationTask | None = None,
    *,
    hand: Hand | None = None,
    surface: Surface | None = None,
    policy: ContactPolicy | None = None,
    relocation: str = "straight",
    posture="elbow_down",
    q_start=None,
    dt: float = 0.01,
    check: bool = True,
    check_options: dict | None = None,
    progress=None,
    tip_radius: float | None = None,
    null_gain: float = 1.0,
    null_target=None,
) -> Plan:
    """Plan a reorientation with ``method`` ("fitted-stratified" or "semi-stratified").

    Parameters
    ----------
    task : ReorientationTask, default ``ReorientationTask()`` (30 deg about [1, 1, 1], 2 deg subsegments).
    hand, surface, policy : default the paper's hand, the egg (eq. 1), the quadrant policy.
    relocation : {"straight", "constant-distance"}, semi-stratified only.
    posture : initial grasp posture for 3-joint fingers, one for all or one per finger:
        "elbow_down" (default: keeps the distal links clear of the egg) or "elbow_up".
    q_start : (nq,), optional; where the IK of redundant fingers starts (their grasp posture).
    dt : sample period [s].
    check : run :func:`stratopt.checks.check_plan` and raise if any check fails.
    check_options : dict, optional
        Thresholds for the checks (keys of :data:`stratopt.checks.DEFAULT_CHECK_OPTIONS`);
        the thresholds among them are stored in ``plan.task["check_options"]`` so that
        ``stratopt check`` judges the plan by them too.
    progress : callable(str) or None, told what is being done.
    tip_radius : float, optional
        Fingertip sphere radius rho [length]; default ``hand.tip_radius`` (from the URDF's
        collision spheres on the fingertip frames: 0 for the paper's hand, 0.012 m for
        the Allegro hand).  With rho > 0 the fingertip frames (the sphere centres) are
        planned on :class:`~hand_models.surfaces.OffsetSurface` (surface, rho), so a
        fitted z = 0 means the fingertip sphere touches the object; the Plan keeps the
        physical surface and ``tip_radius``.
    null_gain : float
        Gain k [1/s] of the null-space pull of redundant fingers (more than 3 joints)
        toward ``null_target`` (:func:`~stratopt.manipulation.trajectory.sample_phases`);
        0 gives minimum-norm rates.  No effect on 3-joint fingers (the paper's hand).
    null_target : (nq,) or "start", optional
        Posture the null-space term pulls toward: joint mid-range (default), the
        initial grasp (``"start"``) or a given configuration [rad].

    Returns
    -------
    Plan
        ``meta`` holds the planning time, the final rotation and contact errors and the
        number of subsegments and relocations.

    Raises
    ------
    InvalidInputError
        Unknown method or relocation.
    InfeasibleTaskError
        If the task cannot be planned with every check passing (names the reason).
    """
    if method not in METHODS:
        raise InvalidInputError(f"unknown method {method!r}; allowed: {', '.join(METHODS)}")
    if relocation not in RELOCATIONS:
        raise InvalidInputError(f"unknown relocation {relocation!r}; allowed: {', '.join(RELOCATIONS)}")
    if not (math.isfinite(dt) and dt > 0):
        raise InvalidInputError(f"dt must be a positive number of seconds, got {dt}")
    say = progress or (lambda _msg: None)
    t_start = time.perf_counter()
    task = task or ReorientationTask()
    hand = hand or Hand.paper()
    surface = surface or Egg()
    policy = policy or PaperQuadrantPolicy()
    p_o = np.asarray(task.p_object, dtype=float)
    F = hand.n_fingers
    rho = hand.tip_radius if tip_radius is None else float(tip_radius)
    if not (math.isfinite(rho) and rho >= 0):
        raise InvalidInputError(f"tip_radius must be a finite number >= 0, got {tip_radius}")
    if not (math.isfinite(null_gain) and null_gain >= 0):
        raise InvalidInputError(f"null_gain must be a finite number >= 0, got {null_gain}")
    physical = surface
    # the fingertip centres move on the surface offset by the tip radius (rho = 0: the surface itself)
    surface = OffsetSurface(physical, rho) if rho > 0 else physical

    say("initial grasp")
    R0 = task.rotation(0.0)
    contacts0 = policy.reference_contacts(surface, R0, p_o)
    grasp = solve_grasp(hand, surface, contacts0, R0, p_o, posture=posture, q_start=q_start)
    say("subsegments (Algorithm 3, steps 1-5)")
    try:
        segs = generate_subsegments(task, surface, policy, contacts0)
    except InfeasibleTaskError as err:
        raise InfeasibleTaskError(f"{task.angle_deg:g} deg about {np.round(task.axis, 4).tolist()} is infeasible: {err}") from err
    if method == "fitted-stratified" and task.target_contacts is not None:
        last = segs[-1]
        tc = np.asarray(task.target_contacts, dtype=float)
        if tc.shape != (F, 2):
            raise InvalidInputError(f"target_contacts must have shape ({F}, 2), got {tc.shape}")
        segs[-1] = Subsegment(last.index, last.phi_start, last.phi_end, last.R_start, last.R_end, last.contacts_start,
                              np.column_stack([tc, np.zeros(F)]))

    phases: list[Phase] = []
    for seg in segs:
        say(f"subsegment {seg.index + 1}/{len(segs)}: {math.degrees(seg.phi_start):.1f} -> {math.degrees(seg.phi_end):.1f} deg")
        flows, _, _ = subsegment_flows(seg, F, p_o, lift=task.lift, move_fingers=method == "fitted-stratified")
        phases += _phases_from_flows(flows, seg.index)
        if method == "semi-stratified":
            for i in range(1, F + 1):
                d_uv = np.asarray(seg.contacts_end[i - 1][:2]) - np.asarray(seg.contacts_start[i - 1][:2])
                d_uv[1] = _wrap(d_uv[1])
                if np.all(np.abs(d_uv) <= RELOCATION_TOL):
                    continue  # already at its reference contact (e.g. on the rotation axis)
                phases += _semi_relocation(seg, i, surface, p_o, task.lift, relocation)

    say(f"joint trajectories ({len(phases)} phases, dt = {dt} s)")
    if isinstance(null_target, str):
        if null_target != "start":
            raise InvalidInputError(f"null_target must be 'start', a configuration (nq,) or None, got {null_target!r}")
        null_q = grasp.q
    else:
        null_q = None if null_target is None else np.asarray(null_target, dtype=float)
        if null_q is not None and (null_q.shape != (hand.nq,) or not np.all(np.isfinite(null_q))):
            raise InvalidInputError(f"null_target must be a finite configuration of shape ({hand.nq},), got {null_q.shape}")
    try:
        samples = sample_phases(hand, surface, phases, grasp.q, R0, grasp.contacts, p_o, dt=dt, null_gain=null_gain,
                                null_target=null_q)
    except InfeasibleTaskError as err:
        raise InfeasibleTaskError(
            f"{task.angle_deg:g} deg about {np.round(task.axis, 4).tolist()} is infeasible with {method}: {err}"
        ) from err
    T = samples.times.size
    tips = np.array([hand.fingertip_positions(q) for q in samples.q])
    R_final = samples.R[-1]
    rot_err = rotation_angle_between(R_final, task.rotation(task.angle))
    goal = segs[-1].contacts_end
    du = samples.fitted[-1, :, 0] - goal[:, 0]
    dv = np.array([_wrap(a - b) for a, b in zip(samples.fitted[-1, :, 1], goal[:, 1])])
    contact_err = float(np.max(np.abs(np.concatenate([du, dv]))))
    relocations = sum(1 for s in samples.segments if s["kind"] == "lower")
    plan = Plan(
        method=method,
        times=samples.times,
        q=samples.q,
        object_position=np.tile(p_o, (T, 1)),
        object_rotation=samples.R,
        surface=physical.to_dict(),
        in_contact=samples.in_contact,
        fitted=samples.fitted,
        fingertips_palm=tips,
        active_input=samples.active_input,
        stratum=samples.stratum,
        segments=samples.segments,
        hand_urdf=hand.urdf or "",
        fingertip_frames=list(hand.fingertip_frames),
        hand_name=hand.name,
        package_dirs=list(hand.package_dirs),
        task={**task.to_dict(), "method": method, "relocation": relocation if method == "semi-stratified" else None,
              "posture": posture, "policy": policy.name, "dt": dt,
              **({"check_options": _threshold_options(check_options)} if _threshold_options(check_options) else {}),
              **({"redundancy": {"rule": "null-space pull toward q_ref", "null_gain": float(null_gain),
                                 "null_target": "mid-range" if null_target is None else
                                 null_target if isinstance(null_target, str) else null_q.tolist()}}
                 if any(f.n_joints > 3 for f in hand.fingers) else {})},
        meta={
            "planning_time_s": time.perf_counter() - t_start,
            "subsegments": [[math.degrees(s.phi_start), math.degrees(s.phi_end)] for s in segs],
            "n_subsegments": len(segs),
            "n_relocations": relocations,
            "final_rotation_error_rad": rot_err,
            "final_contact_error": contact_err,
        },
        tip_radius=rho,
    )
    if check:
        say("checks")
        from stratopt.checks import check_plan

        report = check_plan(plan, **(check_options or {}))
        if not report.passed:
            bad = [r for r in report.results if not r.passed]
            r = bad[0]
            phi = _angle_at(plan, r.time)
            raise InfeasibleTaskError(
                f"{task.angle_deg:g} deg about {np.round(task.axis, 4).tolist()} is infeasible with {method}: "
                f"check {r.name} fails (worst {r.worst:.4g} vs threshold {r.threshold:g} at t = {r.time:.2f} s, "
                f"object turned {phi:.1f} deg" + (f", finger {r.finger}" if r.finger else "") + ")"
                + (f"; also failing: {', '.join(x.name for x in bad[1:])}" if len(bad) > 1 else "")
            )
        plan.meta["checks"] = report.to_dict()
    plan.meta["planning_time_s"] = time.perf_counter() - t_start
    return plan


def _threshold_options(check_options: dict | None) -> dict:
    """The thresholds among ``check_options`` (what a Plan records in ``task["check_options"]``)."""
    from stratopt.checks import DEFAULT_CHECK_OPTIONS

    return {k: float(v) for k, v in (check_options or {}).items() if k in DEFAULT_CHECK_OPTIONS}


def _angle_at(plan: Plan, t: float | None) -> float:
    """Rotation [deg] of the object from its start at time ``t``."""
    if t is None:
        return float("nan")
    k = int(np.clip(np.searchsorted(plan.times, t), 0, plan.n_samples - 1))
    return math.degrees(rotation_angle_between(plan.object_rotation[0], plan.object_rotation[k]))



