"""Reorientation planning of [HLP]_: fitted stratified (Algorithm 2) and semi-stratified (Algorithm 3)."""

from stratopt.manipulation.planners import METHODS, RELOCATIONS, plan_reorientation, subsegment_flows
from stratopt.manipulation.policy import ContactPolicy, NearestPointPolicy, PaperQuadrantPolicy
from stratopt.manipulation.task import ReorientationTask, Subsegment, generate_subsegments

__all__ = [
    "METHODS",
    "RELOCATIONS",
    "plan_reorientation",
    "subsegment_flows",
    "ContactPolicy",
    "NearestPointPolicy",
    "PaperQuadrantPolicy",
    "ReorientationTask",
    "Subsegment",
    "generate_subsegments",
]
