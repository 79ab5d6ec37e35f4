r"""Drift-free control systems :math:`\dot x = \sum_i u_i g_i(x)` (eq. A1 of [HLP]_) on CasADi SX."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError

__all__ = ["DriftlessSystem"]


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

    def __repr__(self) -> str:
        return f"DriftlessSystem({self.name or 'unnamed'}: n={self.n}, m={self.m})"

    def field_matrix(self, x: Sequence[float] | np.ndarray) -> np.ndarray:
        """The fields evaluated at ``x`` as the columns of an (n, m) array."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.n,):
            raise InvalidInputError(f"state has {x.size} entries; this system has n={self.n}")
        return np.array(self._G(x), dtype=float).reshape(self.n, self.m)
