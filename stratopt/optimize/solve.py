r"""Solve the transcription with IPOPT and turn the solution into a Plan.

:func:`optimize_plan` builds the :class:`~stratopt.optimize.transcription.Transcription`
of a Plan, initialises it (``start="warm"``: the stratified plan; ``"cold"``: linear
interpolation in joint space between each phase's end states), runs IPOPT (bundled
with CasADi) and returns a new Plan whose ``solver`` record is::

    {"iterations": int, "success": bool, "wall_time_s": float, "objective": float,
     "max_violation": float, "start": "warm" | "cold", "status": str}

* **Quiet by default.**  IPOPT prints nothing to the terminal (``print_level`` 0,
  ``sb``); its full iteration log (``file_print_level`` 5) goes to a temporary file,
  and anything a backend writes to file descriptor 1 during the solve is captured too;
  both end up in ``plan.meta["optimize"]["ipopt_log"]``.  With ``progress`` a line
  ``iter  objective  inf_pr`` is reported per iteration (``inf_pr`` = the largest
  violation of any constraint at the iterate, unscaled).
* **Failures are errors.**  A return status other than ``Solve_Succeeded`` /
  ``Solved_To_Acceptable_Level`` (e.g. ``Infeasible_Problem_Detected``,
  ``Maximum_Iterations_Exceeded``, ``Restoration_Failed``) raises
  :class:`~stratopt.errors.SolverError` naming the status; the error carries the
  solver record in ``err.record``.  An "acceptable" point whose constraint violation is
  above ``1e-6`` is a failure too (status ``"Acceptable_Point_Infeasible"``).
* **Output samples.**  ``resample="plan"`` (default): the input plan's sample times.
  Knots are the solution exactly; between two knots the fitted coordinates of every
  finger (glued: its contact, z = 0; free: (u, v, z)) are interpolated linearly in time,
  the object pose is the plan's, and each fingertip is put on eq. (29) by Newton's method
  from the linear interpolation of q (Pinocchio).  So contacts hold to ~1e-12 at every
  sample and a free tip's z between knots is between its knot values (>= 0).  How far the
  plain linear interpolation of q would drift is reported as
  ``meta["optimize"]["drift"]["linear_between_knots"]``.  ``resample="knots"``: the knots only.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
import tempfile
import time

import casadi as ca
import numpy as np

from stratopt.errors import IKError, InvalidInputError, PlanningError, SolverError, StratoptError
from stratopt.optimize.transcription import Transcription, TranscriptionOptions

__all__ = ["DEFAULT_IPOPT_OPTIONS", "SUCCESS_STATUSES", "default_margins", "optimize_plan", "solver_record_keys"]

#: IPOPT return statuses counted as success.
SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: IPOPT options used unless overridden by ``ipopt_options`` (same for warm and cold starts).
DEFAULT_IPOPT_OPTIONS = {
    "tol": 1e-8,
    "constr_viol_tol": 1e-9,
    "acceptable_constr_viol_tol": 1e-8,
    "max_iter": 500,
}

#: the keys of the ``solver`` record, in order.
solver_record_keys = ("iterations", "success", "wall_time_s", "objective", "max_violation", "start", "status")

#: largest constraint violation accepted at a returned solution [length, rad].
MAX_ACCEPTED_VIOLATION = 1e-6


@contextlib.contextmanager
def _capture_fd1(sink: list):
    """Redirect file descriptor 1 to a temporary file; append what was written to ``sink``."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        fd = 1
    sys.stdout.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield
        finally:
            try:
                sys.stdout.flush()
            except (OSError, ValueError):
                pass
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode("utf-8", errors="replace")
            if text.strip():
                sink.append(text)


#: the paper hand's margins, in its unit (link lengths); :func:`default_margins` scales them.
PAPER_LIFT = 0.05


def default_margins(plan) -> dict:
    r"""The length-unit margins :func:`optimize_plan` uses when they are left unset, from ``plan``.

    Lengths are in the model's unit (the paper's hand: link lengths; the Allegro: metres),
    so they are scaled by the task's relocation lift :math:`h` (``plan.task["lift"]``,
    0.05 for the paper's hand, 0.01 m for the Allegro): ``z_min`` = 0.4 h,
    ``link_clearance`` = 0.2 h, ``tip_exclusion`` = 2 h (0.02, 0.01, 0.1 for the paper's
    hand).  ``sigma_margin`` = 1.2 x the plan's ``sigma_min_threshold`` check option
    (``plan.task["check_options"]``, else the checks' default 0.05), so the checks between
    knots keep a margin.  Returns ``{"z_min", "sigma_margin", "link_clearance", "tip_exclusion"}``.
    """
    from stratopt.checks import DEFAULT_CHECK_OPTIONS, PLAN_CHECK_OPTIONS

    task = plan.task if isinstance(plan.task, dict) else {}
    checks = task.get(PLAN_CHECK_OPTIONS) if isinstance(task.get(PLAN_CHECK_OPTIONS), dict) else {}
    try:
        lift = float(task.get("lift", PAPER_LIFT))
        sigma = float(checks.get("sigma_min_threshold", DEFAULT_CHECK_OPTIONS["sigma_min_threshold"]))
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"plan.task 'lift' and check option 'sigma_min_threshold' must be numbers: {err}") from err
    if not (math.isfinite(lift) and lift > 0):
        lift = PAPER_LIFT
    return {"z_min": 0.4 * lift, "sigma_margin": 1.2 * sigma, "link_clearance": 0.2 * lift, "tip_exclusion": 2.0 * lift}


def _progress_printer(progress):
    if progress is None or progress is False:
        return None
    if progress is True:
        return lambda msg: print(msg, file=sys.stderr, flush=True)
    if callable(progress):
        return progress
    raise InvalidInputError(f"progress must be None, True or a callable(str), got {progress!r}")


def optimize_plan(
    plan,
    *,
    start: str = "warm",
    knots: int = 8,
    z_min: float | None = None,
    z_ramp: float = 0.05,
    sigma_margin: float | None = None,
    joint_margin: float = 0.01,
    quadrant_margin: float = 0.01,
    link_clearance: float | str | None = "auto",
    tip_exclusion: float | None = None,
    weights: dict | None = None,
    choose_contacts: bool = False,
    fix_goal_contacts: bool = True,
    contact_box: float = 0.6,
    friction: float = 0.5,
    force_closure: bool = True,
    progress=None,
    ipopt_options: dict | None = None,
    resample: str = "plan",
):
    r"""Optimise ``plan``'s joint trajectory over its own contact schedule (see :mod:`stratopt.optimize`).

    Parameters
    ----------
    plan : Plan
        The stratified plan: its phase schedule (``in_contact``), object poses, times and
        contacts define the problem; with ``start="warm"`` it is also the initial guess.
    start : {"warm", "cold"}
        Initial guess: the plan itself, or linear interpolation in joint space between
        the plan's states at each phase's ends (:func:`~stratopt.optimize.transcription.cold_start`).
    knots : int
        Knot intervals per phase of the contact schedule (every phase and flow boundary is a knot too).
    z_min : float, optional
        Free fingertip height above the surface at interior knots [length]; default from
        the plan (:func:`default_margins`: 0.4 x the task's lift, 0.02 for the paper's hand).
    z_ramp : float
        The z bound ramps from 0 to ``z_min`` over this time after lift-off and before landing [s].
    sigma_margin : float, optional
        Lower bound on every finger's :math:`\sigma_{\min}(J_i)` at every knot [length/rad];
        default 1.2 x the plan's ``sigma_min_threshold`` check option (0.06 for the paper's
        hand, 0.012 m for the Allegro).
    joint_margin : float
        Distance kept from the joint limits [rad].
    quadrant_margin : float
        Distance kept inside the paper's quadrants [length] (paper's policy only).
    link_clearance : float, "auto" or None
        Clearance beyond the links' collision radius [length] kept where the formulation
        allows (free fingers, chosen contacts); "auto": 0.2 x the task's lift (0.01 for the
        paper's hand); None: off.
    tip_exclusion : float, optional
        Distal length of the last link without link points [length]; default 2 x the
        task's lift (0.1 for the paper's hand, the length its URDF's collision cylinder
        leaves out).
    weights : dict, optional
        Objective weights ``{"vel": 1.0, "acc": 1e-3, "pull": 0.0, "sigma": 10.0, "clear": 1.0}``.
    choose_contacts : bool
        Also choose every relocation target (u_i, v_i), maximising the max-min
        :math:`\sigma_{\min}` and link clearance over each contact interval.
    fix_goal_contacts : bool
        With ``choose_contacts``: keep the final grasp's contacts at the plan's.
    contact_box : float
        With ``choose_contacts``: chosen (u, v) within this of the plan's [rad].
    friction : float
        Coulomb friction coefficient for the force-closure constraints.
    force_closure : bool
        With ``choose_contacts``: every stance holding a chosen contact must be force-closure
        (internal-force form, :class:`~stratopt.optimize.transcription.TranscriptionOptions`).
    progress : None, True or callable(str)
        ``True`` prints ``iter objective inf_pr`` lines to stderr while IPOPT runs.
    ipopt_options : dict, optional
        Extra IPOPT options (without the ``ipopt.`` prefix), e.g. ``{"max_iter": 50}``.
    resample : {"plan", "knots"}
        Output samples (module docstring).

    Returns
    -------
    Plan
        ``method = "optimized"``, the same contact schedule and object motion, the
        ``solver`` record and ``meta["optimize"]`` (knots, options, constraint
        violations by group, drift at and between knots, IPOPT log, chosen contacts).

    Raises
    ------
    InvalidInputError
        Bad options, or a plan that does not start and end in a grasp.
    SolverError
        IPOPT ended with a failure status (named in the message and in ``err.status``).
    """
    if start not in ("warm", "cold"):
        raise InvalidInputError(f"unknown start {start!r}; allowed: warm, cold")
    if resample not in ("plan", "knots"):
        raise InvalidInputError(f"unknown resample {resample!r}; allowed: plan, knots")
    auto = default_margins(plan)
    z_min = auto["z_min"] if z_min is None else z_min
    sigma_margin = auto["sigma_margin"] if sigma_margin is None else sigma_margin
    if isinstance(link_clearance, str):
        if link_clearance != "auto":
            raise InvalidInputError(f"link_clearance must be a number, 'auto' or None, got {link_clearance!r}")
        link_clearance = auto["link_clearance"]
    tip_exclusion = auto["tip_exclusion"] if tip_exclusion is None else tip_exclusion
    w = {"vel": 1.0, "acc": 1e-3, "pull": 0.0, "sigma": 10.0, "clear": 1.0}
    if weights:
        unknown = set(weights) - set(w)
        if unknown:
            raise InvalidInputError(f"unknown weights {sorted(unknown)}; allowed: {', '.join(w)}")
        w.update(weights)
    opts = TranscriptionOptions(
        knots_per_phase=knots, z_min=z_min, z_ramp=z_ramp, sigma_margin=sigma_margin, joint_margin=joint_margin,
        quadrant_margin=quadrant_margin, link_clearance=link_clearance, tip_exclusion=tip_exclusion, w_vel=w["vel"], w_acc=w["acc"],
        w_pull=w["pull"], choose_contacts=choose_contacts, fix_goal_contacts=fix_goal_contacts,
        contact_box=contact_box, w_sigma=w["sigma"], w_clear=w["clear"], friction=friction, force_closure=force_closure,
    )
    say = _progress_printer(progress)
    t0 = time.perf_counter()
    tr = Transcription(plan, opts)
    build_time = time.perf_counter() - t0
    if say:
        say(f"transcription: {tr.K} knots, {len(tr.schedule.phases)} phases, {tr.opti.nx} variables, "
            f"{tr.opti.ng} constraints ({build_time:.2f} s)")
    tr.set_initial(tr.initial_values(start))
    record, sol, log = _solve(tr, start, ipopt_options, say)
    values = tr.values(sol)
    out = _build_plan(tr, values, record, resample, log, build_time, ipopt_options)
    return out


def _solve(tr: Transcription, start: str, ipopt_options: dict | None, say):
    """Run IPOPT; return (record, solution, log text) or raise SolverError."""
    ip = dict(DEFAULT_IPOPT_OPTIONS)
    for k, v in (ipopt_options or {}).items():
        ip[k.removeprefix("ipopt.")] = v
    fd, log_path = tempfile.mkstemp(prefix="stratopt_ipopt_", suffix=".log")
    os.close(fd)
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.output_file": log_path, "ipopt.file_print_level": 5}
    for k, v in ip.items():
        if k in ("print_level", "sb", "output_file"):
            continue
        opts[f"ipopt.{k}"] = v
    opti = tr.opti
    try:
        opti.solver("ipopt", opts)
    except RuntimeError as err:
        os.unlink(log_path)
        raise InvalidInputError(f"bad IPOPT options: {str(err).splitlines()[-1]}") from err
    if say:
        say(f"{'iter':>4}  {'objective':>14}  {'inf_pr':>9}")

        def cb(i):
            try:
                obj = float(opti.debug.value(tr.J))
                inf = max(tr.violations().values())
            except Exception:  # noqa: BLE001 - progress must never break a solve
                return
            say(f"{int(i):4d}  {obj:14.7e}  {inf:9.2e}")

        opti.callback(cb)
    captured: list = []
    error = None
    t = time.perf_counter()
    try:
        with _capture_fd1(captured):
            sol = opti.solve_limited()
    except RuntimeError as err:  # e.g. NaN in an evaluation: CasADi raises instead of returning
        sol, error = None, err
    wall = time.perf_counter() - t
    opti.callback()  # drop the callback
    try:
        with open(log_path, encoding="utf-8", errors="replace") as fh:
            log = fh.read()
    finally:
        os.unlink(log_path)
    log = log + "".join(captured)
    try:
        stats = opti.stats()
    except RuntimeError:
        stats = {}
    status = str(stats.get("return_status", "casadi_error" if error else "unknown"))
    iters = int(stats.get("iter_count", 0))
    at = sol if sol is not None else None
    try:
        viol = tr.violations(at)
        max_viol = float(max(viol.values())) if viol else 0.0
        objective = float(tr.evaluate(tr.J, at))
    except (RuntimeError, StratoptError):
        viol, max_viol, objective = {}, float("nan"), float("nan")
    ok = error is None and bool(stats.get("success", False)) and status in SUCCESS_STATUSES
    if ok and not (max_viol <= MAX_ACCEPTED_VIOLATION):
        ok, status = False, "Acceptable_Point_Infeasible"
    record = {"iterations": iters, "success": ok, "wall_time_s": float(wall), "objective": objective,
              "max_violation": max_viol, "start": start, "status": status}
    tr.last_violations = viol
    if not ok:
        detail = f"{iters} iterations, {start} start, largest constraint violation {max_viol:.2e}"
        if error is not None and "return_status" not in str(error):
            detail += f"; {str(error).strip().splitlines()[-1]}"
        exc = SolverError(status, detail)
        exc.record = record
        exc.log = log
        exc.violations = viol
        raise exc
    if say:
        say(f"IPOPT: {status} after {iters} iterations in {wall:.2f} s; objective {objective:.6g}, "
            f"max violation {max_viol:.2e}")
    return record, sol, log


def _unwrap_pair(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """b with its v entries (index 1 of each (u, v, z) triple) moved to the copy nearest a's."""
    b = b.copy()
    dv = b[1::3] - a[1::3]
    b[1::3] = a[1::3] + np.remainder(dv + np.pi, 2 * np.pi) - np.pi
    return b


def _build_plan(tr: Transcription, values: dict, record: dict, resample: str, log: str, build_time: float,
                ipopt_options):
    """The optimised Plan (module docstring, "Output samples")."""
    from stratopt.kinematics.fitted_map import object2palm

    plan, sch, hand = tr.plan, tr.schedule, tr.hand
    F, K = tr.F, tr.K
    kn = sch.knots
    Q = values["Q"]
    Wk = np.array(ca.evalf(ca.substitute(tr.W, tr.x_w, ca.DM(tr.pack(values)))), dtype=float) if tr.n_w else tr.W_const
    Wk = np.asarray(Wk, dtype=float).reshape(3 * F, K)
    samples = np.arange(plan.n_samples) if resample == "plan" else kn.copy()
    T = samples.size
    q_out = np.zeros((T, tr.nq))
    fitted = np.zeros((T, F, 3))
    lin_drift = 0.0
    seg = np.clip(np.searchsorted(kn, samples, side="right") - 1, 0, K - 2)
    for j, s in enumerate(samples):
        a = seg[j]
        if kn[a] == s or (a + 1 < K and kn[a + 1] == s):
            kk = a if kn[a] == s else a + 1
            q_out[j] = Q[:, kk]
            fitted[j] = Wk[:, kk].reshape(F, 3)
            continue
        ta, tb = plan.times[kn[a]], plan.times[kn[a + 1]]
        lam = (plan.times[s] - ta) / (tb - ta)
        qa, qb = Q[:, a], Q[:, a + 1]
        wa = Wk[:, a]
        wb = _unwrap_pair(wa, Wk[:, a + 1])
        q_lin = (1 - lam) * qa + lam * qb
        w_lin = ((1 - lam) * wa + lam * wb).reshape(F, 3)
        R, p = plan.object_rotation[s], plan.object_position[s]
        targets = object2palm(tr.tip_surface, R, p, w_lin)
        tips_lin = hand.fingertip_positions(q_lin)
        lin_drift = max(lin_drift, float(np.max(np.linalg.norm(tips_lin - targets, axis=1))))
        q = q_lin.copy()
        for i in range(1, F + 1):
            try:
                # pure Gauss-Newton from the interpolation (no posture pull on a redundant
                # finger, no 2 pi wrap): the nearest solution, continuing the trajectory
                q = hand.solve_finger_ik(i, targets[i - 1], q, null_gain=0.0, wrap=False)
            except IKError as err:
                raise PlanningError(
                    f"resampling the optimised trajectory failed at t = {plan.times[s]:.3f} s, finger {i}: {err}"
                ) from err
        q_out[j] = q
        fitted[j] = w_lin
    fitted[:, :, 1] = np.remainder(fitted[:, :, 1] + np.pi, 2 * np.pi) - np.pi
    tips = np.array([hand.fingertip_positions(q) for q in q_out])
    # drift at the knots (Pinocchio, not the CasADi model)
    knot_drift = 0.0
    for k in range(K):
        tip_k = hand.fingertip_positions(Q[:, k])
        tgt = object2palm(tr.tip_surface, tr.R[k], tr.p[k], Wk[:, k].reshape(F, 3))
        glued = sch.contact_of[k] >= 0
        if glued.any():
            knot_drift = max(knot_drift, float(np.max(np.linalg.norm(tip_k[glued] - tgt[glued], axis=1))))
    R_out = plan.object_rotation[samples]
    sample_targets = np.array([object2palm(tr.tip_surface, R_out[j], plan.object_position[samples[j]], fitted[j])
                               for j in range(T)])
    in_contact = np.asarray(plan.in_contact[samples], dtype=bool)
    res_drift = float(np.max(np.linalg.norm(tips - sample_targets, axis=2)[in_contact])) if in_contact.any() else 0.0
    active = [plan.active_input[s] for s in samples]
    for j, s in enumerate(samples):
        free = np.flatnonzero(~in_contact[j])
        if free.size:
            active[j] = "relocate_" + "".join(str(i + 1) for i in free)
    segments = []
    for sgm in plan.segments:
        d = dict(sgm)
        if d.get("finger") is not None:
            d["active_input"] = f"relocate_{d['finger']}"
        segments.append(d)
    chosen = []
    uv_all = tr.contact_uv(values)
    for c in tr.contact_vars:
        ci = sch.intervals[c]
        chosen.append({"interval": c, "finger": ci.finger, "t_start": float(plan.times[ci.k_start]),
                       "uv_plan": list(ci.uv), "uv": [float(x) for x in uv_all[c]]})
    terms = {name: float(tr.evaluate(e, None)) for name, e in tr.terms.items()}
    meta = dict(plan.meta or {})
    meta.pop("checks", None)
    meta["optimize"] = {
        "source_method": plan.method,
        "n_knots": int(K),
        "knots": [int(k) for k in kn],
        "n_phases": len(sch.phases),
        "resample": resample,
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(tr.options).items()},
        "ipopt_options": {**DEFAULT_IPOPT_OPTIONS, **{str(k): v for k, v in (ipopt_options or {}).items()}},
        "n_variables": int(tr.opti.nx),
        "n_constraints": int(tr.opti.ng),
        "build_time_s": build_time,
        "violations": getattr(tr, "last_violations", {}),
        "objective_terms": terms,
        "drift": {"knots": knot_drift, "linear_between_knots": lin_drift, "samples": res_drift},
        "chosen_contacts": chosen,
        "notes": list(getattr(tr, "notes", [])),
        "ipopt_log": log,
    }
    return plan.with_(
        method="optimized",
        times=plan.times[samples].copy(),
        q=q_out,
        object_position=plan.object_position[samples].copy(),
        object_rotation=R_out.copy(),
        in_contact=in_contact.copy(),
        fitted=fitted,
        fingertips_palm=tips,
        active_input=active,
        stratum=[plan.stratum[s] for s in samples],
        segments=segments,
        task={**(plan.task or {}), "optimized_from": plan.method},
        solver=dict(record),
        meta=meta,
    )
