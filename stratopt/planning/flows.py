r"""Flow sequences: the output of the smooth (Algorithm 4) and stratified (Algorithm 1) planners.

A flow sequence is the product of flows of eqs. (14)–(16) and (35) of [HLP]_,

.. math:: x_F = \Phi^{t_N}_{g_{i_N}} \circ \dots \circ \Phi^{t_1}_{g_{i_1}}(x_I),

stored *in the order applied*: ``steps[0]`` is :math:`\Phi^{t_1}_{g_{i_1}}`, the
rightmost flow of the paper's written composition.  A negative duration is the
reverse flow (:math:`\Phi^{t}_{-g} = \Phi^{-t}_{g}`).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from stratopt.errors import InvalidInputError

if TYPE_CHECKING:  # pragma: no cover
    from stratopt.strata.driftless import DriftlessSystem

__all__ = ["FlowStep", "FlowSequence", "IterationReport"]

StepKind = Literal["moving_on", "moving_off"]


@dataclass(frozen=True)
class FlowStep:
    """One flow :math:`\\Phi^{t}_{g}`: field ``field`` for the signed time ``duration``.

    Attributes
    ----------
    field : int
        Index into the fields of the system the sequence belongs to
        (:attr:`FlowSequence.system`): for :func:`plan_lafferriere_sussmann` the
        system's original fields; for :func:`plan_stratified` the fields of
        :attr:`FlowSequence.system`, see that function.
    duration : float
        Signed time; negative for the reverse flow.
    field_name : str
        Name of the field (for reports).
    stratum : str or None
        Name of the stratum the flow runs in (stratified plans only), e.g. ``"S_234"``.
    kind : {"moving_on", "moving_off"}
        Definition 9 / Definition 8 of [HLP]_: a moving-off step lifts (``duration > 0``)
        or lowers a contact; every step of a smooth plan is ``"moving_on"``.
    """

    field: int
    duration: float
    field_name: str = ""
    stratum: str | None = None
    kind: StepKind = "moving_on"

    def __post_init__(self) -> None:
        if not isinstance(self.field, (int, np.integer)) or self.field < 0:
            raise InvalidInputError(f"FlowStep.field must be a non-negative int, got {self.field!r}")
        if not np.isfinite(self.duration):
            raise InvalidInputError(f"FlowStep.duration must be finite, got {self.duration!r}")
        if self.kind not in ("moving_on", "moving_off"):
            raise InvalidInputError(
                f"FlowStep.kind must be 'moving_on' or 'moving_off', got {self.kind!r}"
            )
        object.__setattr__(self, "field", int(self.field))
        object.__setattr__(self, "duration", float(self.duration))


@dataclass(frozen=True)
class IterationReport:
    """What one pass of Algorithm 4 did (one entry per iteration of the planner).

    Attributes
    ----------
    start, target : numpy.ndarray, shape (n,)
        State the pass planned from and the target it aimed at.
    reached : numpy.ndarray, shape (n,)
        State reached by simulating the pass's flows with the true fields.
    residual : float
        :math:`\\|x_F - x_{reached}\\|_2` after this pass (the final target, not
        ``target``, when a pass aimed at an intermediate point).
    hall_coordinates : numpy.ndarray, shape (z,)
        Forward Hall coordinates :math:`\\tilde h(1)` of (A7) computed in Step 3.
    n_steps : int
        Number of flows the pass contributed.
    labels : tuple of str
        The fields of :math:`F_e` this pass used (Step 1, selected at ``start``).
    """

    start: np.ndarray = field(repr=False)
    target: np.ndarray = field(repr=False)
    reached: np.ndarray = field(repr=False)
    residual: float = 0.0
    hall_coordinates: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    n_steps: int = 0
    labels: tuple[str, ...] = ()


@dataclass(frozen=True)
class FlowSequence:
    """An ordered sequence of flows with the bookkeeping of the planner that made it.

    Attributes
    ----------
    steps : tuple of FlowStep
        In the order applied (``steps[0]`` first).
    system : DriftlessSystem
        The system whose ``fields`` the steps index; :meth:`simulate` runs them on it.
    residuals : tuple of float
        :math:`\\|x_F - x_k\\|_2` after each planner iteration ``k = 1, 2, ...``
        (measured by simulating the flows with the true fields); empty when the
        target equals the start.
    tol : float
        The tolerance the planner iterated to.
    iterations : tuple of IterationReport
        Per-iteration details (Hall coordinates, states).
    extension : object or None
        How Step 1 extended the system (an ``Extension`` of the LS planner).
    meta : dict
        Planner-specific extras (e.g. ``lift_height`` and the bottom plan for
        stratified plans).
    """

    steps: tuple[FlowStep, ...]
    system: DriftlessSystem = field(compare=False, repr=False)
    residuals: tuple[float, ...] = ()
    tol: float = 0.0
    iterations: tuple[IterationReport, ...] = field(default=(), compare=False, repr=False)
    extension: object | None = field(default=None, compare=False, repr=False)
    meta: dict = field(default_factory=dict, compare=False, repr=False)

    def __len__(self) -> int:
        return len(self.steps)

    def __iter__(self) -> Iterator[FlowStep]:
        return iter(self.steps)

    def __getitem__(self, i: int) -> FlowStep:
        return self.steps[i]

    @property
    def fields(self) -> tuple[int, ...]:
        """Field index of each step, in the order applied."""
        return tuple(s.field for s in self.steps)

    @property
    def durations(self) -> np.ndarray:
        """Signed durations, shape (N,)."""
        return np.array([s.duration for s in self.steps], dtype=float)

    @property
    def field_names(self) -> tuple[str, ...]:
        """Field name of each step."""
        return tuple(s.field_name for s in self.steps)

    @property
    def total_time(self) -> float:
        """Sum of :math:`|t_i|` (the time with unit inputs, Step 3.I of Algorithm 4)."""
        return float(np.sum(np.abs(self.durations))) if self.steps else 0.0

    @property
    def reach_error(self) -> float:
        """Residual after the last iteration; for a plan with no iteration (the target
        within ``tol`` of the start) the initial distance, 0 when ``xf == x0``."""
        if self.residuals:
            return float(self.residuals[-1])
        return float(self.meta.get("initial_residual", 0.0))

    @property
    def converged(self) -> bool:
        """Whether the last residual is within ``tol``."""
        return self.reach_error <= self.tol

    def simulate(self, x0: Sequence[float] | np.ndarray, *, return_states: bool = False) -> np.ndarray:
        """Run the flows on :attr:`system` from ``x0`` (see :meth:`DriftlessSystem.simulate`)."""
        return self.system.simulate(self, x0, return_states=return_states)

    def describe(self) -> str:
        """One line per step: index, field name, duration, stratum, kind."""
        lines = []
        for k, s in enumerate(self.steps):
            where = f"  [{s.stratum}, {s.kind}]" if s.stratum is not None else ""
            lines.append(f"{k:3d}  {s.field_name or s.field:>12}  {s.duration:+.6g}{where}")
        return "\n".join(lines)
