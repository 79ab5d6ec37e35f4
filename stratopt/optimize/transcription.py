r"""Transcription of a Plan's phase schedule into a CasADi Opti problem.

The stratified plan fixes *what touches what when*; the optimisation keeps that
schedule and the object's motion and re-shapes the joint trajectory.

Schedule (:class:`Schedule`)
----------------------------
* **Phases** come from ``plan.in_contact``: a phase boundary is the last sample before a
  finger lifts off and the sample where a finger lands.  Between two boundaries the set
  of fingers in contact is constant: ``"object"`` phases (every finger in contact; in
  [HLP]_'s plans the object turns, eq. 28) and ``"relocate"`` phases (some fingers free,
  eq. 31).  The boundaries of the plan's ``segments`` (its flows, e.g. w_o1 | w_o2 |
  w_o3 inside an object phase) are kept as knots too.
* **Knots** are plan samples: every boundary above, plus ``knots_per_phase`` intervals
  spread uniformly in time over every phase (fewer if the phase has fewer samples).
  Times and object poses at the knots are the plan's.
* **Contact intervals**: per finger, the maximal runs of ``in_contact``; each has one
  contact point :math:`c = c(u, v)` in the object frame, from the plan's fitted
  (u, v) at the interval's first sample, or decision variables (``choose_contacts``).

Decision variables and constraints (knot k, object pose :math:`(p_k, R_k)` from the plan)
-----------------------------------------------------------------------------------------
* q at every knot (nq x K); q at the first knot is the plan's start.
* Glued fingers (eq. 29 with z = 0 and constant (u, v), the contact model of section 2):
  :math:`FK_i(q_k) = p_k + R_k\,c(u_i, v_i)`.
* Free fingers: fitted coordinates :math:`w = (u, v, z)` at every interior knot of their
  free run, :math:`FK_i(q_k) = p_k + R_k\,(c(u, v) + z\,n(u, v))` (eq. 29),
  :math:`z \ge z_{\min}` (ramped from 0 over ``z_ramp`` seconds after lift-off and before
  landing), :math:`|u| \le \pi/2 - u_{\text{pole}}`.  The contact ends of the run are glued
  knots (z = 0).
* Joint limits with a margin; singularity margin :math:`\sigma_{\min}(J_i) \ge \varepsilon`
  at every knot for every finger, exactly, through the elementary symmetric functions of
  :math:`J_iJ_i^T - \varepsilon^2 I` (:mod:`stratopt.optimize.geometry`); quadrants (the
  paper's policy, linear in FK): :math:`s_x x \ge m`, :math:`s_y y \ge m` for every
  fingertip.
* Link-to-object clearance where the formulation allows: points along the links (the
  URDF collision radius r_l through each) must have Sampson distance
  :math:`\ge r_l +` ``link_clearance`` at the knots where a finger is free or holds a
  chosen contact.  A glued 3-joint finger on a fixed contact has its links fixed by the
  contact (3 equations, 3 joints), so nothing is imposed there; and a free finger is never
  asked to be clearer than the same link point is at a fixed contact end of its run
  (that bound is plan-determined, the same for warm and cold starts).
* The start and goal object poses are the plan's (all poses are); the start contacts,
  and unless ``choose_contacts`` every contact, are the plan's.
* ``choose_contacts``: each relocation target (u, v) is a decision variable within
  ``contact_box`` of the plan's; every stance (set of simultaneous contacts) holding a
  chosen contact must be force-closure, in the internal-force form (see
  :class:`TranscriptionOptions`), with its contact forces as further variables.

Objective
---------
With :math:`\Delta t_k = t_{k+1} - t_k`, :math:`V_k = (q_{k+1} - q_k)/\Delta t_k`:

.. math::
    J = w_v \sum_k \lVert V_k\rVert^2 \Delta t_k
      + w_a \sum_k \frac{\lVert V_k - V_{k-1}\rVert^2}{(\Delta t_{k-1} + \Delta t_k)/2}
      + w_p \sum_k \lVert q_k - q^{\text{plan}}_k\rVert^2 \bar{\Delta t}_k

the rectangle rules of :math:`\int\lVert\dot q\rVert^2dt`, :math:`\int\lVert\ddot q\rVert^2dt`
and of the distance to the plan (the "pull", off by default).  With ``choose_contacts``
three terms are added, averaged over the knots (and link points) of the chosen contact
intervals: :math:`w_\sigma\,\varepsilon^2\operatorname{tr}((J_iJ_i^T)^{-1})
= w_\sigma\sum_j \varepsilon^2/\sigma_j^2` (large near a singularity, dominated by
:math:`\sigma_{\min}`), :math:`w_d\,\ell/(d - d_{lb} + \ell)` with :math:`\ell = 0.02`
(large when a link point nears its clearance bound), and :math:`10^{-4}` times the mean
squared internal force (the forces form a cone; this picks the smallest and removes the
flat directions).  A max-min epigraph (one slack per interval) was tried first: with
:math:`\sigma_{\min}` nearly constant along an interval, ~10 nearly parallel active
constraints per slack made IPOPT stall (dual infeasibility ~1e-5 for hundreds of
iterations), the smooth terms converge.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hand_models.surfaces import OffsetSurface
from stratopt.errors import InvalidInputError
from stratopt.kinematics.symbolic import SymbolicHand
from stratopt.optimize.geometry import (
    clearance_function,
    link_points,
    offset_function,
    singularity_function,
)

__all__ = [
    "ContactInterval",
    "Phase",
    "Schedule",
    "Transcription",
    "TranscriptionOptions",
    "cold_start",
    "warm_start",
]


# ------------------------------------------------------------------ schedule
@dataclass(frozen=True)
class Phase:
    """One phase of the contact schedule: plan samples ``k_start .. k_end`` (inclusive).

    ``free`` are the 1-based fingers off the surface at the interior samples;
    ``kind`` is ``"object"`` (none free) or ``"relocate"``.
    """

    index: int
    k_start: int
    k_end: int
    free: tuple
    kind: str


@dataclass(frozen=True)
class ContactInterval:
    """Finger ``finger`` (1-based) glued at one contact over plan samples ``k_start .. k_end``.

    ``uv`` (2,) [rad] are the plan's surface parameters of the contact.
    """

    index: int
    finger: int
    k_start: int
    k_end: int
    uv: tuple


@dataclass
class Schedule:
    """Phases, contact intervals and knots of a Plan (see the module docstring).

    Attributes
    ----------
    phases : list of Phase
    intervals : list of ContactInterval
    knots : ndarray of int, shape (K,)
        Plan sample indices of the knots, increasing, first 0 and last T - 1.
    contact_of : ndarray of int, shape (K, F)
        Index into ``intervals`` of the contact finger i holds at knot k, -1 when free.
    """

    phases: list
    intervals: list
    knots: np.ndarray
    contact_of: np.ndarray
    boundaries: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    @property
    def n_knots(self) -> int:
        """K, the number of knots."""
        return int(self.knots.size)

    @classmethod
    def from_plan(cls, plan, knots_per_phase: int = 8) -> Schedule:
        """Build the schedule of ``plan`` with ``knots_per_phase`` intervals per phase."""
        if not isinstance(knots_per_phase, (int, np.integer)) or knots_per_phase < 1:
            raise InvalidInputError(f"knots_per_phase must be an integer >= 1, got {knots_per_phase!r}")
        C = np.asarray(plan.in_contact, dtype=bool)
        T, F = C.shape
        if T < 2:
            raise InvalidInputError("a plan needs at least 2 samples to be optimised")
        if not C[0].all():
            raise InvalidInputError("the plan must start with every finger in contact (a grasp)")
        bset = {0, T - 1}
        for k in range(T - 1):
            if np.any(C[k] & ~C[k + 1]):  # a finger lifts after sample k
                bset.add(k)
            if np.any(C[k + 1] & ~C[k]):  # a finger lands at sample k + 1
                bset.add(k + 1)
        bounds = np.array(sorted(bset), dtype=int)
        phases = []
        for a, b in itertools.pairwise(bounds):
            inner = C[a + 1:b] if b > a + 1 else C[[a]]
            free = tuple(int(i) + 1 for i in np.flatnonzero(~inner[0]))
            phases.append(Phase(len(phases), int(a), int(b), free, "relocate" if free else "object"))
        # the plan's own flow boundaries (segments)
        seg_idx = set()
        for s in plan.segments or []:
            for key in ("t_start", "t_end"):
                t = s.get(key) if isinstance(s, dict) else None
                if t is None:
                    continue
                k = int(np.argmin(np.abs(plan.times - float(t))))
                if abs(plan.times[k] - float(t)) <= 1e-9 * max(1.0, abs(float(t))):
                    seg_idx.add(k)
        knots = set(bset) | seg_idx
        for ph in phases:
            n = min(knots_per_phase, ph.k_end - ph.k_start)
            t = np.linspace(plan.times[ph.k_start], plan.times[ph.k_end], n + 1)
            for tk in t:
                k = ph.k_start + int(np.argmin(np.abs(plan.times[ph.k_start:ph.k_end + 1] - tk)))
                knots.add(k)
        knots = np.array(sorted(knots), dtype=int)
        # contact intervals at the plan's samples
        intervals = []
        contact_at = -np.ones((T, F), dtype=int)
        for i in range(F):
            k = 0
            while k < T:
                if C[k, i]:
                    e = k
                    while e + 1 < T and C[e + 1, i]:
                        e += 1
                    uv = tuple(float(x) for x in plan.fitted[k, i, :2])
                    ci = ContactInterval(len(intervals), i + 1, k, e, uv)
                    intervals.append(ci)
                    contact_at[k:e + 1, i] = ci.index
                    k = e + 1
                else:
                    k += 1
        sch = cls(phases, intervals, knots, contact_at[knots], bounds)
        sch.contact_at = contact_at
        return sch

    def phase_of_knot(self) -> np.ndarray:
        """Index of the phase each knot lies in (boundary knots: the phase they end), shape (K,)."""
        out = np.zeros(self.n_knots, dtype=int)
        for j, k in enumerate(self.knots):
            for ph in self.phases:
                if ph.k_start <= k <= ph.k_end:
                    out[j] = ph.index
                    if k > ph.k_start:
                        break
        return out


# ------------------------------------------------------------------ options
@dataclass(frozen=True)
class TranscriptionOptions:
    r"""Constraint margins and objective weights (units in brackets).

    Attributes
    ----------
    knots_per_phase : int
        Knot intervals per phase of the contact schedule.
    z_min : float
        Clearance of a free fingertip above the surface at interior knots [length].
    z_ramp : float
        The bound on z rises linearly from 0 to ``z_min`` over this time after lift-off and
        falls over it before landing [s] (0: the full ``z_min`` at every interior knot).
    sigma_margin : float
        :math:`\\varepsilon`: lower bound on :math:`\\sigma_{\\min}(J_i)` at every knot [length/rad].
    joint_margin : float
        Distance kept from the joint limits [rad].
    quadrant_margin : float
        How far inside its palm quadrant every fingertip stays [length] (paper policy only).
    link_clearance : float or None
        Clearance kept between the link points' collision geometry (the radius of the
        URDF's sphere or cylinder through each point) and the surface [length]: the
        Sampson distance of a point must be at least radius + link_clearance.  None
        switches the link constraints off.
    link_fractions : tuple of float
        Points along each link (see :func:`stratopt.optimize.geometry.link_points`).
    tip_exclusion : float
        Distal length next to the fingertip without link points [length].
    pole_margin : float
        |u| <= pi/2 - pole_margin for every fitted or chosen u [rad].
    w_vel, w_acc, w_pull : float
        Objective weights (module docstring).
    choose_contacts : bool
        Relocation targets (u, v) become decision variables (item 5 of issue 6).
    fix_goal_contacts : bool
        With ``choose_contacts``: keep the contacts of the final grasp at the plan's.
    contact_box : float
        With ``choose_contacts``: |u - u_plan|, |v - v_plan| <= contact_box [rad].
    w_sigma, w_clear : float
        With ``choose_contacts``: rewards for the max-min sigma_min and link clearance.
    force_closure, friction, friction_margin : bool, float, float
        With ``choose_contacts``: every stance (set of simultaneous contacts) that holds a
        chosen contact must be force-closure with Coulomb friction ``friction``, in the
        internal-force form of [MLS94]_ (Prop. 5.2): there are contact forces
        :math:`f_i` with :math:`\sum_i f_i = 0`, :math:`\sum_i c_i \times f_i = 0`,
        normal components :math:`f_{i,n} = -f_i\cdot n_i \ge 1` and
        :math:`\mu'^2 - \lVert f_{i,t}\rVert^2 / f_{i,n}^2 \ge 0`,
        :math:`\mu' = ` ``friction_margin`` :math:`\cos(\pi/8)\,\mu` (inside the
        checks' 8-edge inscribed pyramid), plus three non-collinear contacts.
    """

    knots_per_phase: int = 8
    z_min: float = 0.02
    z_ramp: float = 0.05
    sigma_margin: float = 0.06
    joint_margin: float = 0.01
    quadrant_margin: float = 0.01
    link_clearance: float | None = 0.01
    link_fractions: tuple = (0.25, 0.5, 0.75, 1.0)
    tip_exclusion: float = 0.1
    pole_margin: float = 0.1
    w_vel: float = 1.0
    w_acc: float = 1e-3
    w_pull: float = 0.0
    choose_contacts: bool = False
    fix_goal_contacts: bool = True
    contact_box: float = 0.6
    w_sigma: float = 10.0
    w_clear: float = 1.0
    force_closure: bool = True
    friction: float = 0.5
    friction_margin: float = 0.95

    def __post_init__(self) -> None:
        for name in ("z_min", "z_ramp", "sigma_margin", "joint_margin", "quadrant_margin", "tip_exclusion", "pole_margin",
                     "w_vel", "w_acc", "w_pull", "contact_box", "w_sigma", "w_clear", "friction", "friction_margin"):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
                raise InvalidInputError(f"{name} must be a finite number, got {v!r}")
        for name in ("z_min", "z_ramp", "sigma_margin", "joint_margin", "tip_exclusion", "pole_margin", "w_vel", "w_acc",
                     "w_pull", "contact_box", "w_sigma", "w_clear", "friction", "friction_margin"):
            if getattr(self, name) < 0:
                raise InvalidInputError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.link_clearance is not None and not math.isfinite(self.link_clearance):
            raise InvalidInputError(f"link_clearance must be a finite number or None, got {self.link_clearance!r}")
        if not isinstance(self.knots_per_phase, (int, np.integer)) or self.knots_per_phase < 1:
            raise InvalidInputError(f"knots_per_phase must be an integer >= 1, got {self.knots_per_phase!r}")


#: bound on each component of an internal contact force (normal components are >= 1) [force units].
FORCE_BOUND = 100.0

#: weight of the mean squared internal force in the objective (regularisation only).
FORCE_WEIGHT = 1e-4


def _quadrant_signs(plan) -> np.ndarray | None:
    """(F, 2) signs of the paper's quadrants when the plan used that policy, else None."""
    policy = (plan.task or {}).get("policy")
    if policy == "paper-quadrants" or (policy is None and plan.hand_name == "paper"):
        from stratopt.manipulation.policy import PaperQuadrantPolicy

        signs = PaperQuadrantPolicy().signs
        if signs.shape[0] == plan.n_fingers:
            return signs
    return None


def _unwrap_to(v: float, ref: float) -> float:
    return ref + math.remainder(v - ref, 2 * math.pi)


# ------------------------------------------------------------- transcription
def knot_function(sym_hand, surface, links, signs, clearance_surface=None) -> ca.Function:
    r"""The constraints of one knot as one SX function (mapped over the knots in :class:`Transcription`).

    ``(q (nq,), w (3F,), R (9,), p (3,), eps (F,)) -> (res (3F,), E (3F,), quad (2F,), d (L,))``:

    * ``res``: :math:`FK_i(q) - p - R\,(c(u_i, v_i) + z_i\,n(u_i, v_i))` with
      :math:`w_i = (u_i, v_i, z_i)` (eq. 29; z = 0 for a glued finger);
    * ``E``: :math:`(e_1, e_2, e_3)` of :math:`J_iJ_i^T - \varepsilon_i^2 I` (singularity margin);
    * ``quad``: :math:`(s_x x_i, s_y y_i)` of every fingertip (empty without quadrant signs);
    * ``d``: Sampson distance of every link point to the surface (object frame);
    * ``trinv``: :math:`\operatorname{tr}((J_iJ_i^T)^{-1}) = \sum_j \sigma_j^{-2}` per finger
      (the smooth singularity measure rewarded with ``choose_contacts``).

    ``R`` is column-major (``R.reshape(-1, order="F")``).  ``surface`` is the one the
    fingertip frames move on (with fingertip spheres of radius :math:`\rho`, the physical
    surface offset by :math:`\rho`, :class:`~hand_models.surfaces.OffsetSurface`: then z is
    the gap between sphere and object, as in ``plan.fitted``); ``clearance_surface`` (default
    ``surface``) is the one the link points keep away from, the physical object.
    """
    F = len(sym_hand.tip_positions)
    q = sym_hand.q
    w = ca.SX.sym("w", 3 * F)
    Rv = ca.SX.sym("R", 9)
    p = ca.SX.sym("p", 3)
    eps = ca.SX.sym("eps", F)
    R = ca.reshape(Rv, 3, 3)
    off = offset_function(surface)
    res = []
    for i, tip in enumerate(sym_hand.tip_positions):
        res.append(tip - p - ca.mtimes(R, off(w[3 * i:3 * i + 3])))
    E = singularity_function(sym_hand)(q, eps)
    E0 = singularity_function(sym_hand)(q, ca.SX.zeros(F))
    trinv = ca.vertcat(*[E0[3 * i + 1] / E0[3 * i + 2] for i in range(F)])  # tr((J J^T)^-1) = e2 / e3
    if signs is not None:
        quad = ca.vertcat(*[ca.vertcat(signs[i, 0] * tip[0], signs[i, 1] * tip[1])
                            for i, tip in enumerate(sym_hand.tip_positions)])
    else:
        quad = ca.SX.zeros(0, 1)
    if links is not None and links.n_points:
        X = links.function(q)
        dist = clearance_function(surface if clearance_surface is None else clearance_surface)
        d = ca.vertcat(*[dist(ca.mtimes(R.T, X[:, j] - p)) for j in range(links.n_points)])
    else:
        d = ca.SX.zeros(0, 1)
    return ca.Function("knot", [q, w, Rv, p, eps], [ca.vertcat(*res), E, quad, d, trinv],
                       ["q", "w", "R", "p", "eps"], ["res", "E", "quad", "d", "trinv"])


class Transcription:
    """The Opti problem of a Plan (see the module docstring).

    Attributes
    ----------
    opti : casadi.Opti
    schedule : Schedule
    Q : casadi.MX, shape (nq, K)
        Joint angles at the knots [rad].
    x_w : casadi.MX, shape (n_w,)
        Fitted coordinates of the free fingertips and the chosen contacts, stacked;
        :attr:`W` = the fitted coordinates of every finger at every knot (3F, K), an affine
        function of ``x_w``.
    free_vars : dict
        ``(finger, run) -> (slice into x_w, knot indices (n,))``; entries (u, v, z) per knot.
    contact_vars : dict
        ``interval index -> slice into x_w`` (u, v) of a chosen contact.
    groups : dict
        Constraint group name -> (MX expression, lower bound, upper bound), for :meth:`violations`.
    """

    def __init__(self, plan, options: TranscriptionOptions | None = None, *, hand=None, surface=None):
        self.plan = plan
        self.options = opt = options or TranscriptionOptions()
        self.hand = hand or plan.hand()
        self.surface = surface or plan.surface_object()
        # fingertip spheres (plan.tip_radius = rho > 0, e.g. the Allegro hand): the fingertip frames
        # move on the surface offset by rho, and z of eq. (29) is the sphere-object gap (plan.fitted)
        self.tip_radius = rho = float(getattr(plan, "tip_radius", 0.0) or 0.0)
        self.tip_surface = OffsetSurface(self.surface, rho) if rho > 0 else self.surface
        self.schedule = sch = Schedule.from_plan(plan, opt.knots_per_phase)
        if not np.all(np.asarray(plan.in_contact[-1], dtype=bool)):
            raise InvalidInputError("the plan must end with every finger in contact (a grasp)")
        if self.hand.nq != plan.q.shape[1]:
            raise InvalidInputError(f"plan q has {plan.q.shape[1]} columns but the hand has nq = {self.hand.nq}")
        self.sym = SymbolicHand(self.hand)
        F, nq, K = plan.n_fingers, self.hand.nq, sch.n_knots
        self.F, self.nq, self.K = F, nq, K
        kn = sch.knots
        self.t = np.asarray(plan.times[kn], dtype=float)
        self.R = np.asarray(plan.object_rotation[kn], dtype=float)
        self.p = np.asarray(plan.object_position[kn], dtype=float)
        self.opti = opti = ca.Opti()
        self.groups: dict = {}
        ulim = math.pi / 2 - opt.pole_margin

        # ---- which contacts are chosen
        last_intervals = {int(sch.contact_of[-1, i]) for i in range(F)}
        chosen = []
        if opt.choose_contacts:
            for ci in sch.intervals:
                if ci.k_start == 0:
                    continue  # the start grasp is fixed
                if opt.fix_goal_contacts and ci.index in last_intervals:
                    continue
                chosen.append(ci.index)

        # ---- layout of x_w: free runs (u, v, z per knot), then chosen contacts (u, v)
        self.free_vars: dict = {}
        n_w = 0
        lbw, ubw = [], []
        for i in range(F):
            k, run = 0, 0
            while k < K:
                if sch.contact_of[k, i] >= 0:
                    k += 1
                    continue
                e = k
                while e + 1 < K and sch.contact_of[e + 1, i] < 0:
                    e += 1
                idx = np.arange(k, e + 1)
                self.free_vars[(i + 1, run)] = (slice(n_w, n_w + 3 * idx.size), idx)
                n_w += 3 * idx.size
                # z >= z_min, ramped over z_ramp [s] after lift-off and before landing: the bound
                # does not grow with the knot density (an instant lift to z_min would)
                ta, tb = self.t[k - 1], self.t[e + 1]
                for kk in idx:
                    ramp = 1.0 if opt.z_ramp <= 0 else min(1.0, (self.t[kk] - ta) / opt.z_ramp,
                                                          (tb - self.t[kk]) / opt.z_ramp)
                    lbw += [-ulim, -np.inf, opt.z_min * ramp]
                    ubw += [ulim, np.inf, np.inf]
                run += 1
                k = e + 1
        self.contact_vars: dict = {}
        for c in chosen:
            uv = sch.intervals[c].uv
            self.contact_vars[c] = slice(n_w, n_w + 2)
            n_w += 2
            lbw += [max(-ulim, uv[0] - opt.contact_box), uv[1] - opt.contact_box]
            ubw += [min(ulim, uv[0] + opt.contact_box), uv[1] + opt.contact_box]
        self.n_w = n_w
        self.x_w = x_w = opti.variable(n_w) if n_w else ca.MX(0, 1)
        # W (3F x K, column-major vec) = W_const + A x_w
        W_const = np.zeros((3 * F, K))
        rows, cols = [], []
        for k in range(K):
            for i in range(F):
                c = sch.contact_of[k, i]
                if c >= 0 and c not in self.contact_vars:
                    W_const[3 * i:3 * i + 2, k] = sch.intervals[c].uv
        for (fi, _), (sl, idx) in self.free_vars.items():
            for j, k in enumerate(idx):
                for m in range(3):
                    rows.append(k * 3 * F + 3 * (fi - 1) + m)
                    cols.append(sl.start + 3 * j + m)
        for c, sl in self.contact_vars.items():
            fi = sch.intervals[c].finger
            for k in np.flatnonzero(sch.contact_of[:, fi - 1] == c):
                for m in range(2):
                    rows.append(k * 3 * F + 3 * (fi - 1) + m)
                    cols.append(sl.start + m)
        self.W_const = W_const
        if n_w:
            A = ca.DM(ca.Sparsity.triplet(3 * F * K, n_w, rows, cols), 1.0)
            W = ca.reshape(ca.vec(ca.DM(W_const)) + ca.mtimes(A, x_w), 3 * F, K)
        else:
            W = ca.MX(ca.DM(W_const))
        self.W = W
        self.Q = Q = opti.variable(nq, K)

        eps = ca.MX(ca.DM(np.full((F, K), opt.sigma_margin)))

        # ---- the knot function, mapped
        self.quadrant_signs = signs = _quadrant_signs(plan)
        self.links = None
        self.notes: list = []
        if opt.link_clearance is not None:
            try:
                clearance_function(self.surface)
            except NotImplementedError:
                self.notes.append(f"link clearance off: the {self.surface.kind} surface has no implicit_expr")
            else:
                self.links = link_points(self.hand, opt.link_fractions, opt.tip_exclusion)
        self.knot_fun = knot_function(self.sym, self.tip_surface, self.links, signs, clearance_surface=self.surface)
        Rcols = ca.DM(self.R.transpose(0, 2, 1).reshape(K, 9).T)  # column-major R per knot
        res, E, quad, d, trinv = self.knot_fun.map(K)(Q, W, Rcols, ca.DM(self.p.T), eps)

        # glued and free contact equations (eq. 29)
        free_mask = sch.contact_of < 0
        glued_rows = [k * 3 * F + 3 * i + m for k in range(K) for i in range(F) if not free_mask[k, i] for m in range(3)]
        free_rows = [k * 3 * F + 3 * i + m for k in range(K) for i in range(F) if free_mask[k, i] for m in range(3)]
        rv = ca.vec(res)
        g_contact = rv[glued_rows]
        opti.subject_to(g_contact == 0)
        self.groups["contact"] = (g_contact, 0.0, 0.0)
        if free_rows:
            g_free = rv[free_rows]
            opti.subject_to(g_free == 0)
            self.groups["free_tip_fk"] = (g_free, 0.0, 0.0)
        if n_w:
            opti.subject_to(opti.bounded(ca.DM(lbw), x_w, ca.DM(ubw)))
            self.groups["fitted_bounds"] = (x_w, np.array(lbw), np.array(ubw))

        # start state
        q0 = np.asarray(plan.q[0], dtype=float)
        opti.subject_to(Q[:, 0] == q0)
        self.groups["start"] = (Q[:, 0] - q0, 0.0, 0.0)

        # joint limits
        lo = np.repeat((self.hand.lower + opt.joint_margin)[:, None], K, axis=1)
        hi = np.repeat((self.hand.upper - opt.joint_margin)[:, None], K, axis=1)
        opti.subject_to(opti.bounded(ca.DM(lo), Q, ca.DM(hi)))
        self.groups["joint_limits"] = (ca.vec(Q), lo.reshape(-1, order="F"), hi.reshape(-1, order="F"))

        # singularity margin
        ev = ca.vec(E)
        opti.subject_to(ev >= 0)
        self.groups["sigma_min"] = (ev, 0.0, np.inf)
        self.E = E

        # force closure of every stance that holds a chosen contact (internal-force form)
        self.stance_forces: dict = {}
        if self.contact_vars and opt.force_closure:
            self._force_closure_constraints()

        # quadrants
        if signs is not None:
            qv = ca.vec(quad)
            opti.subject_to(qv >= opt.quadrant_margin)
            self.groups["quadrant"] = (qv, opt.quadrant_margin, np.inf)

        # link clearance, where the formulation allows: at (knot, finger) pairs whose links the
        # optimiser can move (a free finger, a chosen contact, a redundant finger).  A glued
        # non-redundant finger on a fixed contact has its links fixed by the contact (3 equations,
        # 3 joints): a constraint there could only make the problem infeasible.
        self.link_pairs = np.zeros((K, F), dtype=bool)
        self.link_distance = None
        if self.links is not None and self.links.n_points:
            lp = self.links
            L = lp.n_points
            redundant = np.array([f.n_joints > 3 for f in self.hand.fingers])
            for k in range(K):
                for i in range(F):
                    c = sch.contact_of[k, i]
                    self.link_pairs[k, i] = c < 0 or c in self.contact_vars or redundant[i]
            sel = [(k, l_) for k in range(K) for l_ in range(L) if self.link_pairs[k, lp.finger[l_] - 1]]
            if sel:
                dv = ca.vec(d)[[k * L + l_ for k, l_ in sel]]
                lb_num = self._free_link_bounds(sel, lp.radius + opt.link_clearance)
                self.link_lower = lb_num
                lb = ca.MX(ca.DM(lb_num))
                opti.subject_to(dv - lb >= 0)
                self.groups["link_clearance"] = (dv - lb, 0.0, np.inf)
                self.link_distance = dv
                self.link_sel = np.array(sel, dtype=int)

        # ---- objective
        dt = np.diff(self.t)
        V = (Q[:, 1:] - Q[:, :-1]) / ca.repmat(ca.DM(dt).T, nq, 1)
        J_vel = ca.sum2(ca.sum1(V**2) * ca.DM(dt).T)
        if K > 2:
            mid = 0.5 * (dt[:-1] + dt[1:])
            Acc = V[:, 1:] - V[:, :-1]
            J_acc = ca.sum2(ca.sum1(Acc**2) / ca.DM(mid).T)
        else:
            J_acc = ca.MX(0)
        wq = np.zeros(K)
        wq[:-1] += 0.5 * dt
        wq[1:] += 0.5 * dt
        q_plan = np.asarray(plan.q[kn], dtype=float).T
        J_pull = ca.sum2(ca.sum1((Q - ca.DM(q_plan)) ** 2) * ca.DM(wq).T)
        J = opt.w_vel * J_vel + opt.w_acc * J_acc
        if opt.w_pull > 0:
            J = J + opt.w_pull * J_pull
        # choose_contacts: smooth rewards for sigma_min and clearance over the chosen intervals
        self.terms_extra = {}
        if self.stance_forces:
            J = J + FORCE_WEIGHT * self.J_forces
            self.terms_extra["forces"] = self.J_forces
        if self.contact_vars:
            pairs = [(int(k), sch.intervals[c].finger - 1) for c in self.contact_vars
                     for k in np.flatnonzero(sch.contact_of[:, sch.intervals[c].finger - 1] == c)]
            tv = ca.vec(trinv)[[k * F + i for k, i in pairs]]
            J_sigma = opt.sigma_margin**2 * ca.sum1(tv) / len(pairs)
            J = J + opt.w_sigma * J_sigma
            self.terms_extra["sigma"] = J_sigma
            if self.link_distance is not None:
                chosen_rows = [j for j, (k, l_) in enumerate(self.link_sel)
                               if sch.contact_of[k, lp.finger[l_] - 1] in self.contact_vars]
                if chosen_rows:
                    ell = 0.02
                    gap = self.link_distance[chosen_rows] - ca.DM(self.link_lower[chosen_rows])
                    J_clear = ca.sum1(ell / (gap + ell)) / len(chosen_rows)
                    J = J + opt.w_clear * J_clear
                    self.terms_extra["clearance"] = J_clear
        self.terms = {"velocity": J_vel, "acceleration": J_acc, "pull": J_pull, **self.terms_extra}
        self.J = J
        opti.minimize(J)

    def stances(self) -> list:
        """Every stance of the plan: ``(contact intervals (tuple), first plan sample)``, in time order."""
        sch = self.schedule
        seen, out = set(), []
        for k in range(self.plan.n_samples):
            key = tuple(int(c) for c in sch.contact_at[k] if c >= 0)
            if key not in seen:
                seen.add(key)
                out.append((key, k))
        return out

    def _force_closure_constraints(self) -> None:
        """Internal-force force closure (see :class:`TranscriptionOptions`) for stances with a chosen contact."""
        opt, opti, sch = self.options, self.opti, self.schedule
        mu = opt.friction_margin * math.cos(math.pi / 8) * opt.friction
        u, v = self.surface.sym_u, self.surface.sym_v
        frame = ca.Function("cn", [ca.vertcat(u, v)], [self.surface.sym_point, self.surface.sym_normal])
        funs: dict = {}
        eqs, nrm, cone = [], [], []
        init = {}
        for key, k0 in self.stances():
            if not any(c in self.contact_vars for c in key):
                continue
            n = len(key)
            if n not in funs:
                uv = ca.SX.sym("uv", 2 * n)
                f = ca.SX.sym("f", 3 * n)
                tot, mom, fn, ft2 = ca.SX.zeros(3), ca.SX.zeros(3), [], []
                for j in range(n):
                    cj, nj = frame(uv[2 * j:2 * j + 2])
                    fj = f[3 * j:3 * j + 3]
                    tot += fj
                    mom += ca.cross(cj, fj)
                    fnj = -ca.dot(fj, nj)
                    ftj = fj + fnj * nj
                    fn.append(fnj)
                    ft2.append(mu**2 - ca.dot(ftj, ftj) / fnj**2)  # dimensionless; fn >= 1 is imposed
                funs[n] = ca.Function(f"fc{n}", [uv, f], [ca.vertcat(tot, mom), ca.vertcat(*fn), ca.vertcat(*ft2)])
            uvs = []
            for c in key:
                uvs.append(self.x_w[self.contact_vars[c]] if c in self.contact_vars else ca.DM(sch.intervals[c].uv))
            fvar = opti.variable(3 * n)
            opti.subject_to(opti.bounded(-FORCE_BOUND, fvar, FORCE_BOUND))
            e, fn, ft = funs[n](ca.vertcat(*uvs), fvar)
            eqs.append(e)
            nrm.append(fn)
            cone.append(ft)
            self.stance_forces[key] = fvar
            init[key] = (funs[n], n)
        self._fc_funs = init
        if eqs:
            # the internal forces form a cone: a tiny cost picks the smallest, removing flat directions
            self.J_forces = sum(ca.sumsqr(fv) for fv in self.stance_forces.values()) / len(self.stance_forces)
            eq, fnv, conev = ca.vertcat(*eqs), ca.vertcat(*nrm), ca.vertcat(*cone)
            opti.subject_to(eq == 0)
            opti.subject_to(fnv >= 1.0)
            opti.subject_to(conev >= 0)
            self.groups["force_closure_balance"] = (eq, 0.0, 0.0)
            self.groups["force_closure_normal"] = (fnv, 1.0, np.inf)
            self.groups["force_closure_cone"] = (conev, 0.0, np.inf)

    def internal_forces(self, contact_uv: np.ndarray) -> dict:
        """Internal forces of every constrained stance at the contacts ``contact_uv`` (n_intervals, 2), for the initial guess.

        One linear program per stance (scipy's HiGHS): forces in the 8-edge pyramid that
        circumscribes the smooth cone of half-angle atan(mu') (edges at mu' / cos(pi/8)),
        normal components >= 1, and the smallest L1 residual of the 6 balance equations
        (zero when such an internal force exists).  Returns ``{stance key: (3 n,) forces}``
        in the object frame.
        """
        from scipy.optimize import linprog

        opt = self.options
        mu_edge = opt.friction_margin * opt.friction
        out = {}
        for key in self.stance_forces:
            pts = np.array([self.surface.point(*contact_uv[c]) for c in key])
            nrs = np.array([self.surface.normal(*contact_uv[c]) for c in key])
            cols = []
            for pj, nj in zip(pts, nrs):
                t1 = np.cross(nj, [0.0, 0.0, 1.0])
                if np.linalg.norm(t1) < 1e-6:
                    t1 = np.cross(nj, [1.0, 0.0, 0.0])
                t1 /= np.linalg.norm(t1)
                t2 = np.cross(nj, t1)
                for th in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                    e = -nj + mu_edge * (math.cos(th) * t1 + math.sin(th) * t2)
                    cols.append(np.concatenate([e, np.cross(pj, e)]))
            A = np.array(cols).T  # (6, 8 n): wrench of each edge (unit normal component)
            n = len(key)
            m = 8 * n
            # variables: lambda (m), s+ (6), s- (6); minimise the residual, then the force size
            c = np.concatenate([1e-3 * np.ones(m), np.ones(12)])
            A_eq = np.hstack([A, np.eye(6), -np.eye(6)])
            G = np.zeros((n, m + 12))
            for j in range(n):
                G[j, 8 * j:8 * j + 8] = -1.0  # sum of an edge's weights = its normal force >= 1
            res = linprog(c, A_eq=A_eq, b_eq=np.zeros(6), A_ub=G, b_ub=-np.ones(n), bounds=(0, None),
                          method="highs")
            lam = res.x[:m] if res.status == 0 else np.ones(m) / 8
            f = np.zeros(3 * n)
            for j in range(n):
                f[3 * j:3 * j + 3] = A[:3, 8 * j:8 * j + 8] @ lam[8 * j:8 * j + 8]
            out[key] = np.clip(f, -FORCE_BOUND, FORCE_BOUND)
        return out

    def _free_link_bounds(self, sel, delta) -> np.ndarray:
        """Lower bounds of the link constraints ``sel`` [(knot, point)]: ``delta`` (per point), but never more than the
        clearance of the same point at a fixed contact end of the free run (plan-determined, so the same
        for warm and cold starts): a free finger is not asked to be clearer than where it must land."""
        sch, lp = self.schedule, self.links
        dist = clearance_function(self.surface)
        cache: dict = {}

        def end_clearance(k_end: int, l_: int) -> float:
            key = (k_end, l_)
            if key not in cache:
                X = np.array(lp.function(self.plan.q[sch.knots[k_end]]), dtype=float)[:, l_]
                xo = self.R[k_end].T @ (X - self.p[k_end])
                cache[key] = float(dist(xo))
            return cache[key]

        delta = np.broadcast_to(np.asarray(delta, dtype=float), (lp.n_points,))
        out = np.array([delta[l_] for _, l_ in sel], dtype=float)
        for j, (k, l_) in enumerate(sel):
            i = lp.finger[l_] - 1
            if sch.contact_of[k, i] >= 0:
                continue
            a = k
            while a > 0 and sch.contact_of[a, i] < 0:
                a -= 1
            b = k
            while b < self.K - 1 and sch.contact_of[b, i] < 0:
                b += 1
            for e in (a, b):
                c = sch.contact_of[e, i]
                if c >= 0 and c not in self.contact_vars:
                    out[j] = min(out[j], end_clearance(e, l_))
        return out

    # ------------------------------------------------------------ initial guesses
    def initial_values(self, start: str) -> dict:
        """Numeric initial guess ``{"Q": (nq, K), "W": {(finger, run): (3, n)}, "C": {interval: (2,)}}``.

        ``start`` is ``"warm"`` (:func:`warm_start`) or ``"cold"`` (:func:`cold_start`).
        """
        if start == "warm":
            return warm_start(self)
        if start == "cold":
            return cold_start(self)
        raise InvalidInputError(f"unknown start {start!r}; allowed: warm, cold")

    def pack(self, values: dict) -> np.ndarray:
        """x_w (n_w,) from the ``W`` and ``C`` entries of ``values``."""
        x = np.zeros(self.n_w)
        for key, (sl, _) in self.free_vars.items():
            x[sl] = np.asarray(values["W"][key], dtype=float).reshape(-1, order="F")
        for c, sl in self.contact_vars.items():
            x[sl] = values["C"][c]
        return x

    def unpack(self, Q, x_w) -> dict:
        """Inverse of :meth:`pack` (plus Q)."""
        x_w = np.asarray(x_w, dtype=float).reshape(-1)
        W = {key: x_w[sl].reshape(3, -1, order="F") for key, (sl, _) in self.free_vars.items()}
        C = {c: x_w[sl].copy() for c, sl in self.contact_vars.items()}
        return {"Q": np.asarray(Q, dtype=float).reshape(self.nq, self.K), "W": W, "C": C}

    def set_initial(self, values: dict) -> None:
        """Put ``values`` (from :meth:`initial_values`) into the Opti problem; internal forces from them."""
        opti = self.opti
        opti.set_initial(self.Q, values["Q"])
        if self.n_w:
            opti.set_initial(self.x_w, self.pack(values))
        if self.stance_forces:
            forces = self.internal_forces(self.contact_uv(values))
            for key, var in self.stance_forces.items():
                opti.set_initial(var, forces[key])

    def values(self, at=None) -> dict:
        """The solution or current iterate (``at`` as in :meth:`evaluate`) in the layout of :meth:`initial_values`."""
        Q = self.evaluate(self.Q, at)
        x = self.evaluate(self.x_w, at) if self.n_w else np.zeros(0)
        return self.unpack(Q, x)

    def contact_uv(self, values: dict) -> np.ndarray:
        """(n_intervals, 2) contact parameters [rad]: chosen ones from ``values``, the others the plan's."""
        out = np.array([ci.uv for ci in self.schedule.intervals], dtype=float).reshape(-1, 2)
        for c, uv in values.get("C", {}).items():
            out[c] = uv
        return out

    def evaluate(self, expr, at=None) -> np.ndarray:
        """Numeric value of an expression: ``at=None`` the current iterate (``opti.debug``), ``"initial"`` the
        initial guess, or a solution object."""
        if at is None:
            val = self.opti.debug.value(expr)
        elif isinstance(at, str) and at == "initial":
            val = self.opti.value(expr, self.opti.initial())
        else:
            val = at.value(expr)
        return np.array(val, dtype=float)

    def violations(self, at=None) -> dict:
        """Largest violation of every constraint group, ``{name: float}`` (``at`` as in :meth:`evaluate`)."""
        out = {}
        for name, (expr, lo, hi) in self.groups.items():
            v = self.evaluate(expr, at).reshape(-1)
            lo_a = np.broadcast_to(np.asarray(lo, dtype=float), v.shape)
            hi_a = np.broadcast_to(np.asarray(hi, dtype=float), v.shape)
            viol = np.maximum(lo_a - v, 0.0) + np.maximum(v - hi_a, 0.0)
            out[name] = float(viol.max()) if viol.size else 0.0
        return out


def warm_start(tr: Transcription) -> dict:
    """The stratified plan at the knots: q, the fitted (u, v, z) of free fingers (v unwrapped), the plan's contacts."""
    plan, kn = tr.plan, tr.schedule.knots
    Q = np.asarray(plan.q[kn], dtype=float).T.copy()
    W = {}
    for key, (_, idx) in tr.free_vars.items():
        i = key[0] - 1
        w = np.asarray(plan.fitted[kn[idx], i, :], dtype=float).T.copy()
        ref = plan.fitted[kn[idx[0]] - 1, i, 1] if kn[idx[0]] > 0 else w[1, 0]
        for j in range(w.shape[1]):
            w[1, j] = _unwrap_to(w[1, j], ref)
            ref = w[1, j]
        W[key] = w
    C = {c: np.array(tr.schedule.intervals[c].uv, dtype=float) for c in tr.contact_vars}
    return {"Q": Q, "W": W, "C": C}


def cold_start(tr: Transcription) -> dict:
    r"""Linear interpolation in joint space between each phase's end states.

    For every phase [a, b] of the schedule and every knot at sample k inside it,
    :math:`q = q_a + \frac{t_k - t_a}{t_b - t_a}(q_b - q_a)` with :math:`q_a, q_b` the
    plan's joint angles at the phase ends; a free fingertip's (u, v, z) is interpolated
    the same way between the plan's contacts at the ends of its free run (so z = 0, and
    IPOPT starts by pushing it to ``z_min``); chosen contacts start at the plan's.
    """
    plan, sch = tr.plan, tr.schedule
    kn = sch.knots
    times = plan.times
    Q = np.zeros((tr.nq, tr.K))
    for j, k in enumerate(kn):
        ph = next(p for p in sch.phases if p.k_start <= k <= p.k_end)
        a, b = ph.k_start, ph.k_end
        s = 0.0 if b == a else (times[k] - times[a]) / (times[b] - times[a])
        Q[:, j] = (1 - s) * plan.q[a] + s * plan.q[b]
    W = {}
    for key, (_, idx) in tr.free_vars.items():
        i = key[0] - 1
        ka, kb = kn[idx[0] - 1], kn[idx[-1] + 1]  # the glued knots around the run
        wa = np.asarray(plan.fitted[ka, i], dtype=float).copy()
        wb = np.asarray(plan.fitted[kb, i], dtype=float).copy()
        wb[1] = _unwrap_to(wb[1], wa[1])
        s = (times[kn[idx]] - times[ka]) / (times[kb] - times[ka])
        W[key] = (wa[:, None] * (1 - s)[None, :] + wb[:, None] * s[None, :])
    C = {c: np.array(sch.intervals[c].uv, dtype=float) for c in tr.contact_vars}
    return {"Q": Q, "W": W, "C": C}
