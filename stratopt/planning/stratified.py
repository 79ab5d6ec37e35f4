r"""Goodwine's stratified motion planner, Algorithm 1 of [HLP]_ (section 3).

Steps as implemented:

1. The *multiple stratified system* is the given
   :class:`~stratopt.strata.StratifiedSystem` (its strata and their fields).
   Corollary 1 is checked first (:meth:`StratifiedSystem.check_switching`): a system
   with a moving-on field that does not commute with a moving-off one (as
   :math:`\Sigma_f`, Proposition 1) is refused with
   :class:`~stratopt.errors.SwitchingNotPossibleError` naming the pair.
2. The *bottom stratified system* (17): the moving-on fields of every stratum,
   restricted to the bottom stratum :math:`S_b`
   (:meth:`StratifiedSystem.bottom_stratified_system`; for :math:`\Sigma_{fitted}`
   this is eq. (34), 14 constant fields on 14 states).
3. The *bottom stratified extended system* (18) and
4. smooth planning on it: :func:`plan_lafferriere_sussmann` on the bottom system
   does both (Step 1 of Algorithm 4 adds the Hall brackets when the fields do not
   span; for eq. (34) none are needed).
5. *Moving-off insertion*: walking the smooth plan, each flow of a field of stratum
   :math:`S_I` needs the contacts of :math:`S_b` that are not in :math:`I` lifted.
   Between two neighbouring flows of different strata, the contacts no longer needed
   off are lowered first, then the newly needed ones lifted (so the hand never holds
   the object with fewer contacts than it must); at the end every contact is lowered.
   A lift is the flow of the moving-off field of that contact
   (:meth:`BottomStratifiedSystem.moving_off_field`) for ``+lift_height``, signed so
   that :math:`L_g\phi_k > 0` (outward); the lowering is the same flow reversed.
   Because every moving-off field commutes with every moving-on field (Corollary 1),
   lift, flow, lower is the flow itself (Proposition 1, Example 3), so the inserted
   plan reaches what the smooth plan reaches on the bottom stratum.

On :math:`\Sigma_{fitted}` the result has the shape of eq. (35) in applied order:
``v_o1, v_o2, v_o3, w_o1, w_o2, w_o3`` in :math:`S_{1234}`, then for each finger
:math:`i`: lift :math:`z_i`, :math:`u_i`, :math:`v_i` (in the stratum without
:math:`i`), lower :math:`z_i` — one input at a time, fingers decoupled (flows of zero
length are omitted).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError, PlanningError
from stratopt.planning.flows import FlowSequence, FlowStep
from stratopt.planning.lafferriere_sussmann import plan_lafferriere_sussmann
from stratopt.strata.driftless import DriftlessSystem
from stratopt.strata.stratified import StratifiedSystem

__all__ = ["plan_stratified"]

#: Tolerance on |phi_k(x)| for x0 and xf to count as lying on the bottom stratum.
ON_STRATUM_TOL = 1e-9


def _stratum_label(system: StratifiedSystem, active: frozenset[int]) -> str:
    for s in system.strata:
        if s.active == active:
            return s.name
    # not one of the system's strata: name it the way the models do (1-based contacts)
    if not active:
        return "S_0"
    sep = "," if len(system.constraints) > 9 else ""
    return "S_" + sep.join(str(k + 1) for k in sorted(active))


def plan_stratified(
    stratified_system: StratifiedSystem,
    x0: Sequence[float] | np.ndarray,
    xf: Sequence[float] | np.ndarray,
    *,
    lift_height: float = 0.1,
    max_iterations: int = 10,
    tol: float = 1e-10,
    **smooth_options,
) -> FlowSequence:
    r"""Stratified motion planning, Algorithm 1 of [HLP]_ (module docstring for the steps).

    Parameters
    ----------
    stratified_system : StratifiedSystem
        Must satisfy Corollary 1 at ``x0``.
    x0, xf : array_like, shape (n,)
        Full states on the bottom stratum (every contact of :math:`S_b` holds:
        :math:`|\phi_k| \le 10^{-9}`).
    lift_height : float
        Duration of each moving-off flow (> 0); for :math:`\Sigma_{fitted}` the lift
        height :math:`z_i` [length units of eq. 1].
    max_iterations, tol
        Passed to :func:`plan_lafferriere_sussmann` on the bottom stratified system.
    **smooth_options
        Further keywords of :func:`plan_lafferriere_sussmann` (``max_degree``,
        ``order``, ``substitution``, ``rank_tol``).

    Returns
    -------
    FlowSequence
        ``.system`` is a :class:`DriftlessSystem` on the *full* state whose fields are
        the bottom stratified system's fields as full-state expressions (indices
        ``0 .. m_b - 1``, the same order as ``bottom.system.fields``), followed by one
        moving-off field per contact of :math:`S_b` in constraint order (index
        ``m_b + j`` for the ``j``-th active constraint; ``meta["moving_off_index"]``
        maps constraint to index).  ``.field`` of each step indexes that list, so
        ``plan.simulate(x0)`` (or ``plan.system.simulate(plan, x0)``) runs the plan on
        the full state.  Every step has ``.stratum`` (the stratum the flow runs in; a
        lift or lowering runs in the higher stratum) and ``.kind``.
        ``.residuals`` are those of the smooth plan; ``meta`` holds
        ``"bottom"`` (the BottomStratifiedSystem), ``"bottom_plan"`` (the smooth
        FlowSequence on it), ``"lift_height"`` and ``"full_reach_error"`` (the plan
        simulated on the full state).

    Raises
    ------
    SwitchingNotPossibleError
        Corollary 1 fails (the message names a non-commuting pair).
    InvalidInputError
        Malformed arguments, or ``x0``/``xf`` off the bottom stratum.
    RankConditionError, PlanningError
        From the smooth planner on the bottom stratified system.
    """
    if not isinstance(stratified_system, StratifiedSystem):
        raise InvalidInputError(
            f"stratified_system must be a StratifiedSystem, got {type(stratified_system).__name__}"
        )
    S = stratified_system
    x0 = S._point(x0, "x0")
    xf = S._point(xf, "xf")
    if not (isinstance(lift_height, (int, float, np.floating)) and np.isfinite(lift_height) and lift_height > 0):
        raise InvalidInputError(f"lift_height must be a finite number > 0, got {lift_height!r}")
    bottom_stratum = S.bottom_stratum
    for what, x in (("x0", x0), ("xf", xf)):
        vals = S.constraint_values(x)
        for k in sorted(bottom_stratum.active):
            if abs(vals[k]) > ON_STRATUM_TOL:
                raise InvalidInputError(
                    f"{what} is not on the bottom stratum {bottom_stratum.name}: "
                    f"{S.constraint_names[k]}({what}) = {vals[k]:.3g}, must be 0"
                )
    # Step 1 / Corollary 1
    S.check_switching(x0)
    # Step 2: eq. (17)
    bottom = S.bottom_stratified_system(x0)
    if bottom.system.m == 0:  # pragma: no cover - a bottom system needs fields
        raise PlanningError("the bottom stratified system has no fields")
    # Steps 3-4: extension and smooth planning on the bottom stratified system
    smooth = plan_lafferriere_sussmann(
        bottom.system, bottom.reduce(x0), bottom.reduce(xf),
        max_iterations=max_iterations, tol=tol, **smooth_options,
    )
    # The full-state field list: bottom fields, then one moving-off field per contact.
    active = sorted(bottom_stratum.active)
    m_b = len(bottom.fields)
    off_fields = [bottom.moving_off_field(k) for k in active]
    off_index = {k: m_b + j for j, k in enumerate(active)}
    lift_sign = {}
    for k, f in zip(active, off_fields):
        d = ca.Function("Lg_phi", [S.state], [S.lie_derivative(f, k, 1)])
        val = float(np.array(d(x0)).reshape(-1)[0])
        lift_sign[k] = -1.0 if val < 0 else 1.0
    full = DriftlessSystem(
        S.state,
        [f.expr for f in bottom.fields] + [f.expr for f in off_fields],
        field_names=[f.name for f in bottom.fields] + [f.name for f in off_fields],
        state_names=S.state_names,
        name=f"{S.name} (stratified plan fields)".strip(),
    )
    # Step 5: moving-off insertion
    steps: list[FlowStep] = []
    lifted: set[int] = set()
    b_active = frozenset(bottom_stratum.active)

    def lower(k: int) -> None:
        where = _stratum_label(S, b_active - frozenset(lifted))
        steps.append(FlowStep(off_index[k], -lift_sign[k] * lift_height, off_fields[active.index(k)].name,
                              where, "moving_off"))
        lifted.discard(k)

    def lift(k: int) -> None:
        lifted.add(k)
        where = _stratum_label(S, b_active - frozenset(lifted))
        steps.append(FlowStep(off_index[k], lift_sign[k] * lift_height, off_fields[active.index(k)].name,
                              where, "moving_off"))

    for st in smooth.steps:
        stratum = S.stratum(bottom.field_strata[st.field])
        needed = set(b_active - stratum.active)
        for k in sorted(lifted - needed):
            lower(k)
        for k in sorted(needed - lifted):
            lift(k)
        steps.append(FlowStep(st.field, st.duration, st.field_name, stratum.name, "moving_on"))
    for k in sorted(lifted):
        lower(k)
    plan = FlowSequence(
        steps=tuple(steps),
        system=full,
        residuals=smooth.residuals,
        tol=smooth.tol,
        iterations=smooth.iterations,
        extension=smooth.extension,
        meta={
            "bottom": bottom,
            "bottom_plan": smooth,
            "lift_height": float(lift_height),
            "moving_off_index": dict(off_index),
            "initial_residual": smooth.meta.get("initial_residual", 0.0),
        },
    )
    full_error = float(np.linalg.norm(full.simulate(plan, x0) - xf)) if steps else float(
        np.linalg.norm(xf - x0)
    )
    plan.meta["full_reach_error"] = full_error
    if full_error > 10 * max(smooth.reach_error, smooth.tol) + 1e-9:
        raise PlanningError(
            f"the stratified plan reaches xf only to {full_error:.2e} on the full state while the "
            f"smooth plan reaches {smooth.reach_error:.2e}: a moving-off field does not commute "
            f"with the moving-on flows along the path"
        )
    return plan
