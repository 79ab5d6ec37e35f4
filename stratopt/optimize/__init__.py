r"""Trajectory optimisation warm-started by the stratified plan (issue 6).

The stratified planners of [HLP]_ give a kinematically valid plan; this package keeps
its contact schedule and object motion and re-optimises the joint trajectory with
CasADi's Opti and IPOPT, adding what the paper's software left out: joint limits, a
singularity margin, fingertip and link clearance, quadrants.

>>> from stratopt.optimize import optimize_plan          # doctest: +SKIP
>>> opt = optimize_plan(plan, start="warm")              # Plan, opt.solver = {...}

See ``docs/optimization.md`` for the formulation, the warm/cold benchmark and the
chosen-contact relocations.
"""

from stratopt.optimize.solve import (
    DEFAULT_IPOPT_OPTIONS,
    SUCCESS_STATUSES,
    default_margins,
    optimize_plan,
    solver_record_keys,
)
from stratopt.optimize.transcription import (
    ContactInterval,
    Phase,
    Schedule,
    Transcription,
    TranscriptionOptions,
    cold_start,
    knot_function,
    warm_start,
)

__all__ = [
    "DEFAULT_IPOPT_OPTIONS",
    "SUCCESS_STATUSES",
    "ContactInterval",
    "Phase",
    "Schedule",
    "Transcription",
    "TranscriptionOptions",
    "cold_start",
    "default_margins",
    "knot_function",
    "optimize_plan",
    "solver_record_keys",
    "warm_start",
]
