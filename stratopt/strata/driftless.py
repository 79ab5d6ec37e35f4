r"""Drift-free control systems :math:`\dot x = \sum_i u_i g_i(x)` (eq. A1 of [HLP]_) on CasADi SX."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError, PlanningError

__all__ = ["DriftlessSystem"]


def _affine_flow(A: np.ndarray, y: np.ndarray, nilpotent: bool) -> np.ndarray:
    r""":math:`e^{A} y` for a small matrix: the finite series when ``A`` is nilpotent,
    else Taylor to degree 20 with scaling and squaring (``|A| / 2^s <= 1/2``), which is
    accurate to rounding."""
    if nilpotent:
        out = y.copy()
        term = y.copy()
        for k in range(1, A.shape[0] + 1):
            term = A @ term / k
            if not term.any():
                break
            out = out + term
        return out
    norm = float(np.max(np.sum(np.abs(A), axis=1)))
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    B = A / 2.0**s
    E = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for k in range(1, 21):
        term = term @ B / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E @ y


class DriftlessSystem:
    r"""A drift-free system :math:`\dot x = g_1(x) u_1 + \dots + g_m(x) u_m`, eq. (A1).

    Parameters
    ----------
    state : casadi.SX, shape (n, 1)
        Purely symbolic state vector.
    fields : sequence of casadi.SX, each shape (n, 1)
        Control vector fields as expressions of ``state``.
    field_names : sequence of str, optional
        Names of the fields (default ``g1..gm``).
    state_names : sequence of str, optional
        Names of the state coordinates (default ``x1..xn``).
    name : str, optional
        A label for reports.
    """

    def __init__(
        self,
        state: ca.SX,
        fields: Sequence[ca.SX],
        field_names: Sequence[str] | None = None,
        state_names: Sequence[str] | None = None,
        name: str = "",
    ):
        state = ca.SX(state)
        if state.shape[1] != 1 and state.shape[0] == 1:
            state = state.T
        if state.shape[1] != 1 or not state.is_valid_input():
            raise InvalidInputError(
                f"state must be a column of distinct SX symbols, got shape {state.shape}"
            )
        n = state.shape[0]
        if len(fields) == 0:
            raise InvalidInputError("a DriftlessSystem needs at least one vector field")
        cols = []
        for i, g in enumerate(fields):
            g = ca.SX(g)
            if g.shape == (1, n) and n != 1:
                g = g.T
            if g.shape != (n, 1):
                raise InvalidInputError(f"field {i} has shape {g.shape}; expected ({n}, 1)")
            free = set(map(str, ca.symvar(g))) - set(map(str, ca.symvar(state)))
            if free:
                raise InvalidInputError(
                    f"field {i} depends on symbols that are not state coordinates: {sorted(free)}"
                )
            cols.append(g)
        self.state = state
        self.fields: tuple[ca.SX, ...] = tuple(cols)
        self.n = n
        self.m = len(cols)
        self.field_names = tuple(field_names) if field_names is not None else tuple(
            f"g{i + 1}" for i in range(self.m)
        )
        self.state_names = tuple(state_names) if state_names is not None else tuple(
            f"x{i + 1}" for i in range(n)
        )
        if len(self.field_names) != self.m:
            raise InvalidInputError(f"{len(self.field_names)} field names for {self.m} fields")
        if len(self.state_names) != n:
            raise InvalidInputError(f"{len(self.state_names)} state names for {n} states")
        self.name = name
        self._G = ca.Function("G", [state], [ca.horzcat(*cols)])
        self._flow_cache: dict[int, object] = {}
        self._kinds: tuple[str, ...] | None = None

    def __repr__(self) -> str:
        return f"DriftlessSystem({self.name or 'unnamed'}: n={self.n}, m={self.m})"

    def field_matrix(self, x: Sequence[float] | np.ndarray) -> np.ndarray:
        """The fields evaluated at ``x`` as the columns of an (n, m) array."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.n,):
            raise InvalidInputError(f"state has {x.size} entries; this system has n={self.n}")
        return np.array(self._G(x), dtype=float).reshape(self.n, self.m)

    # ------------------------------------------------------------------ flows
    #: CVODES tolerances for fields without a closed-form flow (absolute and relative);
    #: measured flow errors are ~1e-12 on O(1) states and durations.
    CVODES_TOL = 1e-14

    def field_kinds(self) -> tuple[str, ...]:
        r"""How the flow of each field is computed: ``"constant"``, ``"affine"`` or ``"nonlinear"``.

        A field whose Jacobian is structurally zero is *constant* (flow
        :math:`x + t g`); one whose Jacobian does not depend on the state is *affine*
        (:math:`g(x) = Jx + c`, flow by the exponential of the augmented matrix
        :math:`\begin{bmatrix} J & c \\ 0 & 0 \end{bmatrix}`); any other field is
        integrated by CVODES with tolerances :attr:`CVODES_TOL`.
        """
        if self._kinds is None:
            kinds = []
            for g in self.fields:
                J = ca.jacobian(g, self.state)
                if J.nnz() == 0 or ca.is_equal(ca.simplify(J), ca.SX.zeros(J.shape)) or not ca.depends_on(
                    g, self.state
                ):
                    kinds.append("constant")
                elif not ca.depends_on(J, self.state):
                    kinds.append("affine")
                else:
                    kinds.append("nonlinear")
            self._kinds = tuple(kinds)
        return self._kinds

    def _flow_map(self, i: int):
        if i in self._flow_cache:
            return self._flow_cache[i]
        kind = self.field_kinds()[i]
        g = self.fields[i]
        if kind == "constant":
            c = np.array(ca.Function("c", [self.state], [g])(np.zeros(self.n)), dtype=float).reshape(-1)
            fn = ("constant", c)
        elif kind == "affine":
            J = np.array(ca.Function("J", [self.state], [ca.jacobian(g, self.state)])(np.zeros(self.n)),
                         dtype=float).reshape(self.n, self.n)
            c = np.array(ca.Function("c", [self.state], [g])(np.zeros(self.n)), dtype=float).reshape(-1)
            M = np.zeros((self.n + 1, self.n + 1))
            M[: self.n, : self.n] = J
            M[: self.n, self.n] = c
            P = np.linalg.matrix_power(M, self.n + 1)
            fn = ("affine", (M, not P.any()))
        else:
            tau = ca.SX.sym("tau")
            opts = {"abstol": self.CVODES_TOL, "reltol": self.CVODES_TOL, "max_num_steps": 200000}
            try:
                F = ca.integrator(
                    f"flow_{i}", "cvodes", {"x": self.state, "p": tau, "ode": tau * g}, 0.0, 1.0, opts
                )
            except RuntimeError as err:  # pragma: no cover - CasADi build without CVODES
                raise PlanningError(f"cannot build the CVODES flow of field {i}: {err}") from err
            fn = ("nonlinear", F)
        self._flow_cache[i] = fn
        return fn

    def flow(self, field: int, duration: float, x0: Sequence[float] | np.ndarray) -> np.ndarray:
        r""":math:`\Phi^{t}_{g_i}(x_0)`: the flow of field ``field`` for the signed time ``duration``.

        Parameters
        ----------
        field : int
            Index of the field (0-based).
        duration : float
            Signed time; negative for the reverse flow.
        x0 : array_like, shape (n,)

        Returns
        -------
        numpy.ndarray, shape (n,)
        """
        if not isinstance(field, (int, np.integer)) or not 0 <= field < self.m:
            raise InvalidInputError(
                f"field index {field!r} out of range; this system has {self.m} fields (0..{self.m - 1})"
            )
        x = self._as_state(x0, "x0")
        t = float(duration)
        if not np.isfinite(t):
            raise InvalidInputError(f"duration must be finite, got {duration!r}")
        if t == 0.0:
            return x.copy()
        kind, data = self._flow_map(int(field))
        if kind == "constant":
            out = x + t * data
        elif kind == "affine":
            M, nilpotent = data
            out = _affine_flow(t * M, np.append(x, 1.0), nilpotent)[: self.n]
        else:
            try:
                out = np.array(data(x0=x, p=t)["xf"], dtype=float).reshape(-1)
            except RuntimeError as err:
                raise PlanningError(
                    f"CVODES failed on the flow of field {self.field_names[field]} for t={t:g}: {err}"
                ) from err
        if not np.all(np.isfinite(out)):
            raise PlanningError(
                f"the flow of field {self.field_names[field]} for t={t:g} left the finite states"
            )
        return out

    def simulate(
        self,
        flow_sequence: Iterable,
        x0: Sequence[float] | np.ndarray,
        *,
        return_states: bool = False,
    ) -> np.ndarray:
        r"""Reached state of a flow sequence, integrating the true fields.

        The steps are applied in order, :math:`x_k = \Phi^{t_k}_{g_{i_k}}(x_{k-1})` (see
        :meth:`flow`): closed form for constant and affine fields, CVODES otherwise.

        Parameters
        ----------
        flow_sequence : FlowSequence, or iterable of FlowStep or of ``(field, duration)``
            ``.field`` indexes :attr:`fields`.
        x0 : array_like, shape (n,)
        return_states : bool
            Return all the states ``x_0, ..., x_N`` instead of the last one.

        Returns
        -------
        numpy.ndarray, shape (n,) or (N + 1, n)
        """
        other = getattr(flow_sequence, "system", None)
        if other is not None and other is not self and (other.n != self.n or other.m != self.m):
            raise InvalidInputError(
                f"the flow sequence belongs to a system with n={other.n}, m={other.m}; "
                f"this one has n={self.n}, m={self.m}"
            )
        steps = getattr(flow_sequence, "steps", flow_sequence)
        x = self._as_state(x0, "x0")
        states = [x]
        for k, s in enumerate(steps):
            if hasattr(s, "field"):
                i, t = s.field, s.duration
            else:
                try:
                    i, t = s
                except (TypeError, ValueError) as err:
                    raise InvalidInputError(
                        f"step {k} is {s!r}; expected a FlowStep or a (field, duration) pair"
                    ) from err
            x = self.flow(i, t, x)
            states.append(x)
        return np.stack(states) if return_states else x

    def _as_state(self, x, what: str) -> np.ndarray:
        try:
            x = np.asarray(x, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise InvalidInputError(f"{what} must be a numeric vector of length {self.n}") from err
        if x.shape != (self.n,):
            raise InvalidInputError(f"{what} has {x.size} entries; this system has n={self.n}")
        if not np.all(np.isfinite(x)):
            raise InvalidInputError(f"{what} must be finite, got {x}")
        return x
