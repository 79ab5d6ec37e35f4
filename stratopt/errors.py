"""One exception tree for stratopt.

Every error a user can provoke derives from :class:`StratoptError`; the CLI turns
any of them into one line on stderr and exit code 2.  Errors raised by a backend
(CasADi, Pinocchio, IPOPT) are re-raised as one of these ``from err``.
"""

from __future__ import annotations

__all__ = [
    "StratoptError",
    "InvalidInputError",
    "FrameNotFoundError",
    "SingularConfigurationError",
    "SurfaceSingularityError",
    "ProjectionError",
    "IKError",
    "UnsupportedModelError",
    "RankConditionError",
    "SwitchingNotPossibleError",
    "PlanningError",
    "InfeasibleTaskError",
    "PlanFormatError",
    "SolverError",
]


class StratoptError(Exception):
    """Base of every error stratopt raises on purpose."""


class InvalidInputError(StratoptError, ValueError):
    """An argument is malformed: wrong shape, non-finite, out of its allowed range."""


class FrameNotFoundError(StratoptError, KeyError):
    """A frame or joint name is not in the model; the message lists the valid names."""

    def __init__(self, name: str, valid: list[str] | tuple[str, ...], what: str = "frame"):
        self.name = name
        self.valid = tuple(valid)
        shown = ", ".join(self.valid[:20]) + (" ..." if len(self.valid) > 20 else "")
        super().__init__(f"unknown {what} {name!r}; valid {what}s: {shown}")

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class SingularConfigurationError(StratoptError):
    """A finger Jacobian is (near) singular where it must be inverted."""

    def __init__(self, finger: int, sigma_min: float, tol: float):
        self.finger = finger
        self.sigma_min = sigma_min
        self.tol = tol
        super().__init__(
            f"finger {finger} is singular: sigma_min of its 3xN linear Jacobian is "
            f"{sigma_min:.3e} < tolerance {tol:.1e}"
        )


class SurfaceSingularityError(StratoptError):
    """The surface parametrization is singular (e.g. at the poles u = +-pi/2)."""


class ProjectionError(StratoptError):
    """A point could not be projected onto the surface along its normal."""


class IKError(StratoptError):
    """Inverse kinematics found no solution for a target."""


class UnsupportedModelError(StratoptError):
    """A Pinocchio model uses a joint type the symbolic transcription does not handle."""


class RankConditionError(StratoptError):
    """A system fails the Lie algebra rank condition up to the depth tried."""


class SwitchingNotPossibleError(StratoptError):
    """A stratified system fails Corollary 1: a moving-on and a moving-off field do not commute."""


class PlanningError(StratoptError):
    """A planner could not produce a result meeting its tolerance."""


class InfeasibleTaskError(PlanningError):
    """A requested task cannot be carried out with every check passing."""


class PlanFormatError(StratoptError):
    """A Plan file is missing, unreadable or does not follow the schema."""


class SolverError(StratoptError):
    """An optimisation solver (IPOPT) ended with a failure status."""

    def __init__(self, status: str, message: str = ""):
        self.status = status
        super().__init__(f"solver failed with status {status!r}" + (f": {message}" if message else ""))
