"""Planners: Lafferriere–Sussmann (Algorithm 4) and Goodwine's stratified planner (Algorithm 1) of [HLP]_."""

from stratopt.planning.flows import FlowSequence, FlowStep, IterationReport
from stratopt.planning.free_nilpotent import FreeNilpotentAlgebra
from stratopt.planning.lafferriere_sussmann import Extension, extend_system, plan_lafferriere_sussmann
from stratopt.planning.stratified import plan_stratified

__all__ = [
    "FlowSequence",
    "FlowStep",
    "IterationReport",
    "FreeNilpotentAlgebra",
    "Extension",
    "extend_system",
    "plan_lafferriere_sussmann",
    "plan_stratified",
]
