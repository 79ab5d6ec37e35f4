"""stratopt: stratified geometric manipulation planning with fingertip relocations.

An implementation of Harmati, Lantos and Payandeh, *On fitted stratified and
semi-stratified geometric manipulation planning with fingertip relocations* [HLP]_,
on Pinocchio (kinematics) and CasADi (symbolic vector fields, optimisation).

The public names below are imported lazily (PEP 562), so ``import stratopt`` and the
CLI commands that need only part of the toolkit start fast.
"""

from __future__ import annotations

import importlib

from stratopt.errors import StratoptError

__version__ = "0.1.0"

_LAZY = {
    "DriftlessSystem": "stratopt.strata.driftless",
    "FlowSequence": "stratopt.planning",
    "FlowStep": "stratopt.planning",
    "plan_lafferriere_sussmann": "stratopt.planning",
    "plan_stratified": "stratopt.planning",
    "Field": "stratopt.strata",
    "Stratum": "stratopt.strata",
    "StratifiedSystem": "stratopt.strata",
    "fitted_system": "stratopt.strata",
    "palm_system": "stratopt.strata",
    "Plan": "stratopt.plan",
    "plan_reorientation": "stratopt.manipulation",
    "ReorientationTask": "stratopt.manipulation",
    "check_plan": "stratopt.checks",
}

__all__ = ["StratoptError", "__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'stratopt' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
