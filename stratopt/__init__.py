"""stratopt: stratified geometric manipulation planning with fingertip relocations.

An implementation of Harmati, Lantos and Payandeh, *On fitted stratified and
semi-stratified geometric manipulation planning with fingertip relocations* [HLP]_,
on Pinocchio (kinematics) and CasADi (symbolic vector fields, optimisation).
"""

from stratopt.errors import StratoptError
from stratopt.strata.driftless import DriftlessSystem
from stratopt.planning import FlowSequence, FlowStep, plan_lafferriere_sussmann, plan_stratified
from stratopt.strata import Field, Stratum, StratifiedSystem, fitted_system, palm_system

__version__ = "0.1.0"

__all__ = ["StratoptError", "DriftlessSystem", "__version__"]
__all__ += ["FlowSequence", "FlowStep", "plan_lafferriere_sussmann", "plan_stratified"]
__all__ += ["Field", "Stratum", "StratifiedSystem", "fitted_system", "palm_system"]
