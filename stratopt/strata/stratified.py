r"""Stratified systems (section 3 of [HLP]_, after Goodwine): strata from contact constraints.

A :class:`StratifiedSystem` has one state :math:`x \in \mathbb{R}^n`, one scalar
contact function :math:`\phi_k(x)` per finger (contact ``k`` holds iff
:math:`\phi_k(x) = 0`) and a list of :class:`Stratum`: each names the set of active
constraints and carries the control fields of the subsystem valid there (Algorithm 1,
step 1).

Moving-on and moving-off fields (Definitions 8, 9) are *computed* from the
constraints.  For a field :math:`g` of a stratum :math:`S` and a lower stratum
:math:`L` (whose active set contains that of :math:`S`) with :math:`x_0 \in L`:

* :math:`g` is **moving on** at :math:`x_0` if its flow from :math:`x_0` stays in
  :math:`L` (Def. 9), i.e. :math:`\phi_k(\Phi^t_g(x_0)) = 0` for small :math:`t` and
  every :math:`k` active in :math:`L`.  For analytic data this is
  :math:`L_g^j \phi_k(x_0) = 0` for all :math:`j \ge 1`.  It is decided, in this
  order: *structurally* when :math:`L_g \phi_k` simplifies to zero (then every flow
  keeps :math:`\phi_k` constant); *identically* when :math:`L_g\phi_k` is
  numerically zero at :math:`x_0` and at seeded points around it (``n_points`` in a
  box of half-width ``radius``; the flows keep :math:`\phi_k` constant near
  :math:`x_0`); otherwise *iterated*, from :math:`L_g^j \phi_k(x_0)`,
  :math:`j = 1, \dots,` ``lie_order`` (default 4), all zero meaning "stays".
* :math:`g` is **moving off** otherwise (Def. 8): the existence of contact :math:`k`
  depends on it.  The first order :math:`j` with :math:`L_g^j\phi_k(x_0) \ne 0` is
  recorded.

Corollary 1 is then checked on every pair (moving on, moving off): for each higher
stratum :math:`S` and the bottom stratum :math:`S_b`, every moving-off field of
:math:`S` (relative to :math:`S_b`) against every moving-on field of :math:`S_b` and
of :math:`S` (the "substratum and higher strata" of Corollary 1), with the bracket
zero-tested by :mod:`stratopt.lie.zero` (structurally, else numerically at ``x0`` and
seeded points near it in the full state space).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError, SwitchingNotPossibleError
from stratopt.lie.brackets import as_column
from stratopt.lie.zero import DEFAULT_ATOL, ZeroTest, sample_points, zero_tests
from stratopt.strata.driftless import DriftlessSystem

__all__ = [
    "Field",
    "Stratum",
    "StratifiedSystem",
    "Classification",
    "FieldClassification",
    "LieDerivativeTest",
    "BracketPair",
    "BottomStratifiedSystem",
    "format_entries",
]


@dataclass(frozen=True, eq=False)
class Field:
    """A named control vector field.

    Attributes
    ----------
    name : str
        Stable readable name (e.g. ``"w_o2"``, ``"dp_f1x"``, ``"z_1"``).
    expr : casadi.SX, shape (n, 1)
        The field as an expression of the system's state.
    paper_name : str or None
        The name the paper gives it, if any (e.g. ``"f2"`` of eq. 26, ``"g1"`` of eq. 27).
    """

    name: str
    expr: ca.SX
    paper_name: str | None = None

    def __repr__(self) -> str:
        extra = f", paper_name={self.paper_name!r}" if self.paper_name else ""
        return f"Field({self.name!r}{extra})"


@dataclass(frozen=True, eq=False)
class Stratum:
    """A stratum :math:`S_I`: the constraints that hold there and its control fields.

    Attributes
    ----------
    name : str
        e.g. ``"S_1234"``, ``"S_234"``, ``"S_0"``.
    active : frozenset of int
        0-based indices of the constraints :math:`\\phi_k = 0` that hold.
    fields : tuple of Field
        The control fields of the subsystem on this stratum (eqs. 19, 21, 28, 31).
    """

    name: str
    active: frozenset[int]
    fields: tuple[Field, ...]

    def __repr__(self) -> str:
        return f"Stratum({self.name!r}, active={sorted(self.active)}, fields={list(self.field_names)})"

    @property
    def field_names(self) -> tuple[str, ...]:
        """Names of the fields, in order."""
        return tuple(f.name for f in self.fields)

    @property
    def codim(self) -> int:
        """Number of active constraints."""
        return len(self.active)

    def field(self, name: str) -> Field:
        """The field called ``name`` (its ``name`` or its ``paper_name``)."""
        for f in self.fields:
            if f.name == name:
                return f
        for f in self.fields:
            if f.paper_name == name:
                return f
        valid = ", ".join(self.field_names)
        raise InvalidInputError(f"stratum {self.name} has no field {name!r}; valid fields: {valid}")


@dataclass(frozen=True)
class LieDerivativeTest:
    """How a field was found to keep or break one constraint at ``x0``.

    Attributes
    ----------
    constraint : int
        0-based constraint index ``k``.
    keeps : bool
        Whether the flow from ``x0`` stays on :math:`\\phi_k = 0`.
    order : int or None
        First ``j`` with :math:`L_g^j \\phi_k(x_0) \\ne 0` (``None`` if it keeps).
    value : float
        That derivative's value at ``x0`` (0.0 if it keeps).
    method : {"structural", "identically", "iterated"}
        ``structural``: :math:`L_g\\phi_k` simplified to 0 or to a nonzero constant;
        ``identically``: :math:`L_g\\phi_k` is numerically zero at ``x0`` and at the
        seeded points near it, so flows keep :math:`\\phi_k` constant there;
        ``iterated``: decided from :math:`L_g^j\\phi_k(x_0)`, j = 1 .. ``lie_order``
        (a nonzero value at ``x0`` at order 1 is reported this way too).
    lie_order : int
        Highest order the iterated route may evaluate.
    """

    constraint: int
    keeps: bool
    order: int | None
    value: float
    method: str
    lie_order: int

    def describe(self, names: Sequence[str] | None = None) -> str:
        """One line, e.g. ``phi_1: leaves at order 1 (L^1 phi(x0) = 0.707, iterated)``."""
        name = names[self.constraint] if names else f"phi_{self.constraint + 1}"
        if self.keeps:
            how = {
                "structural": "L_g phi simplifies to 0",
                "identically": "L_g phi = 0 at x0 and at the seeded points near it",
            }.get(self.method, f"L^j phi(x0) = 0 for j <= {self.lie_order}")
            return f"{name}: keeps ({how})"
        return f"{name}: leaves at order {self.order} (L^{self.order} phi(x0) = {self.value:.3g}, {self.method})"


@dataclass(frozen=True)
class FieldClassification:
    """Definitions 8 and 9 applied to one field of ``stratum`` relative to ``lower``."""

    field: Field
    stratum: str
    lower: str
    moving_on: bool
    breaks: frozenset[int]
    tests: tuple[LieDerivativeTest, ...]

    def describe(self, names: Sequence[str] | None = None) -> str:
        """One line per decision."""
        kind = "moving on" if self.moving_on else "moving off"
        parts = "; ".join(t.describe(names) for t in self.tests if not t.keeps) or "keeps every contact"
        return f"{self.field.name} of {self.stratum} w.r.t. {self.lower}: {kind} ({parts})"


class Classification(NamedTuple):
    """``(moving_on, moving_off)`` fields of a stratum relative to a lower stratum."""

    moving_on: tuple[Field, ...]
    moving_off: tuple[Field, ...]


def format_entries(vec: np.ndarray, tol: float = 1e-9) -> str:
    """Nonzero entries in the paper's 1-based numbering, e.g. ``+1*e9 - 0.5*e7`` (``0`` if none)."""
    vec = np.asarray(vec, dtype=float).reshape(-1)
    parts = []
    for i in np.where(np.abs(vec) > tol)[0]:
        v = float(vec[i])
        mag = abs(v)
        coef = f"{mag:.4g}"
        parts.append(("+" if v > 0 else "-") + f"{coef}*e{i + 1}")
    if not parts:
        return "0"
    s = " ".join(parts)
    return s[1:] if s.startswith("+") else s


@dataclass(frozen=True, eq=False)
class BracketPair:
    """One (moving-on, moving-off) pair of Corollary 1 and its bracket.

    Attributes
    ----------
    stratum : str
        The higher stratum whose moving-off field is considered.
    lower : str
        The stratum it switches to (the bottom stratum).
    moving_on : Field
    on_stratum : str
        Stratum the moving-on field belongs to (the bottom one or ``stratum``).
    moving_off : Field
    bracket : casadi.SX, shape (n, 1)
        :math:`[g_{on}, g_{off}]` by eq. (A2).
    commute : bool
        Whether the bracket vanishes (per ``zero_test``).
    zero_test : ZeroTest
        How that was decided.
    bracket_at_x0 : numpy.ndarray, shape (n,)
        The bracket evaluated at ``x0``.
    """

    stratum: str
    lower: str
    moving_on: Field
    on_stratum: str
    moving_off: Field
    bracket: ca.SX
    commute: bool
    zero_test: ZeroTest
    bracket_at_x0: np.ndarray

    @property
    def decided_by(self) -> str:
        """How the zero test decided."""
        return self.zero_test.describe()

    @property
    def label(self) -> str:
        """``[moving_on,moving_off]`` with the fields' names."""
        return f"[{self.moving_on.name},{self.moving_off.name}]"

    def nonzero_entries(self, tol: float = 1e-9) -> tuple[tuple[int, float], ...]:
        """``(index, value)`` of the nonzero entries at ``x0``, 1-based as in the paper."""
        v = self.bracket_at_x0
        return tuple((int(i) + 1, float(v[i])) for i in np.where(np.abs(v) > tol)[0])

    def entries_str(self, tol: float = 1e-9) -> str:
        """The bracket at ``x0`` as ``+1*e9`` etc. (1-based)."""
        return format_entries(self.bracket_at_x0, tol)

    def __repr__(self) -> str:
        return (
            f"BracketPair({self.stratum}: {self.label} = {self.entries_str()} at x0, "
            f"commute={self.commute}; {self.decided_by})"
        )


class StratifiedSystem:
    r"""A stratified control system (Definitions 1-4, Algorithm 1 step 1 of [HLP]_).

    Parameters
    ----------
    state : casadi.SX, shape (n, 1)
        Purely symbolic state.
    constraints : sequence of casadi.SX scalars
        :math:`\phi_k(x)`; contact ``k`` holds iff :math:`\phi_k(x) = 0`.
    strata : sequence of Stratum
        Distinct names; ``active`` indices in ``range(len(constraints))``.
    state_names, constraint_names : sequence of str, optional
    name : str, optional
    initial_state : array_like, shape (n,), optional
        Default ``x0`` of the analyses (e.g. the initial grasp).
    lie_order : int
        Highest iterated Lie derivative :math:`L_g^j\phi_k` evaluated by the
        classification (default 4).
    atol : float
        Tolerance of the numeric zero tests (see :mod:`stratopt.lie.zero`).
    n_points, radius, seed
        Seeded random points (``x0 +- radius`` box) of the numeric bracket zero tests.
    metadata : dict, optional
        Free-form description kept as ``.metadata`` (the models record their
        equations, chart and strata set there).
    """

    def __init__(
        self,
        state: ca.SX,
        constraints: Sequence[ca.SX],
        strata: Sequence[Stratum],
        *,
        state_names: Sequence[str] | None = None,
        constraint_names: Sequence[str] | None = None,
        name: str = "",
        initial_state: Sequence[float] | np.ndarray | None = None,
        lie_order: int = 4,
        atol: float = DEFAULT_ATOL,
        n_points: int = 16,
        radius: float = 0.1,
        seed: int = 0,
        metadata: dict | None = None,
    ):
        state = ca.SX(state)
        if state.shape[1] != 1 and state.shape[0] == 1:
            state = state.T
        if state.shape[1] != 1 or not state.is_valid_input():
            raise InvalidInputError(f"state must be a column of distinct SX symbols, got shape {state.shape}")
        n = state.shape[0]
        state_syms = set(map(str, ca.symvar(state)))

        def check_depends(e: ca.SX, what: str) -> None:
            free = set(map(str, ca.symvar(e))) - state_syms
            if free:
                raise InvalidInputError(f"{what} depends on symbols that are not state coordinates: {sorted(free)}")

        cons = []
        for k, phi in enumerate(constraints):
            phi = ca.SX(phi)
            if phi.numel() != 1:
                raise InvalidInputError(f"constraint {k} has shape {phi.shape}; expected a scalar")
            check_depends(phi, f"constraint {k}")
            cons.append(phi)
        strata = list(strata)
        if not strata:
            raise InvalidInputError("a StratifiedSystem needs at least one stratum")
        seen: set[str] = set()
        checked: list[Stratum] = []
        for s in strata:
            if not isinstance(s, Stratum):
                raise InvalidInputError(f"strata must be Stratum objects, got {type(s).__name__}")
            if s.name in seen:
                raise InvalidInputError(f"duplicate stratum name {s.name!r}")
            seen.add(s.name)
            bad = [k for k in s.active if not (isinstance(k, (int, np.integer)) and 0 <= k < len(cons))]
            if bad:
                raise InvalidInputError(
                    f"stratum {s.name} activates constraints {bad}; valid indices are 0..{len(cons) - 1}"
                )
            names = [f.name for f in s.fields]
            if len(set(names)) != len(names):
                raise InvalidInputError(f"stratum {s.name} has duplicate field names {names}")
            fields = []
            for f in s.fields:
                expr = f.expr if isinstance(f.expr, ca.SX) and f.expr.shape == (n, 1) else as_column(
                    f.expr, n, f"field {f.name} of {s.name}"
                )
                fields.append(f if expr is f.expr else Field(f.name, expr, f.paper_name))
            if fields and not set(map(str, ca.symvar(ca.horzcat(*[f.expr for f in fields])))) <= state_syms:
                for f in fields:  # find the culprit for the message
                    check_depends(f.expr, f"field {f.name} of {s.name}")
            checked.append(
                s if tuple(fields) == s.fields and all(isinstance(k, int) for k in s.active)
                else Stratum(s.name, frozenset(int(k) for k in s.active), tuple(fields))
            )
        self.state: ca.SX = state
        self.n: int = n
        self.constraints: tuple[ca.SX, ...] = tuple(cons)
        self.strata: tuple[Stratum, ...] = tuple(checked)
        self.state_names = tuple(state_names) if state_names is not None else tuple(f"x{i + 1}" for i in range(n))
        if len(self.state_names) != n:
            raise InvalidInputError(f"{len(self.state_names)} state names for {n} states")
        self.constraint_names = (
            tuple(constraint_names) if constraint_names is not None else tuple(f"phi_{k + 1}" for k in range(len(cons)))
        )
        if len(self.constraint_names) != len(cons):
            raise InvalidInputError(f"{len(self.constraint_names)} constraint names for {len(cons)} constraints")
        self.name = name
        self.initial_state = None if initial_state is None else self._point(initial_state, "initial_state")
        if not isinstance(lie_order, int) or lie_order < 1:
            raise InvalidInputError(f"lie_order must be an integer >= 1, got {lie_order!r}")
        self.lie_order = lie_order
        self.atol = float(atol)
        self.n_points = int(n_points)
        self.radius = float(radius)
        self.seed = int(seed)
        self.metadata: dict = dict(metadata or {})
        self._phi_fun = ca.Function("phi", [state], [ca.vertcat(*cons)]) if cons else None
        self._class_cache: dict = {}
        self._lie_cache: dict = {}
        self._jac_cache: dict = {}
        self._pairs_cache: dict = {}

    # ------------------------------------------------------------------ basics
    def __repr__(self) -> str:
        return (
            f"StratifiedSystem({self.name or 'unnamed'}: n={self.n}, {len(self.constraints)} constraints, "
            f"strata={[s.name for s in self.strata]})"
        )

    def _point(self, x, what: str = "x0") -> np.ndarray:
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.n,):
            raise InvalidInputError(f"{what} has {x.size} entries; this system has n={self.n}")
        if not np.all(np.isfinite(x)):
            raise InvalidInputError(f"{what} must be finite")
        return x

    def _x0(self, x0) -> np.ndarray:
        if x0 is None:
            if self.initial_state is None:
                raise InvalidInputError(f"{self.name or 'system'} has no initial_state; pass x0")
            return self.initial_state
        return self._point(x0)

    @property
    def stratum_names(self) -> tuple[str, ...]:
        """Names of the strata, in order."""
        return tuple(s.name for s in self.strata)

    def stratum(self, name: str | Stratum) -> Stratum:
        """The stratum called ``name``; the error lists the valid names."""
        if isinstance(name, Stratum):
            name = name.name
        for s in self.strata:
            if s.name == name:
                return s
        raise InvalidInputError(f"unknown stratum {name!r}; valid strata: {', '.join(self.stratum_names)}")

    @property
    def bottom_stratum(self) -> Stratum:
        """The stratum with the most active constraints (Definition 3)."""
        most = max(s.codim for s in self.strata)
        tops = [s for s in self.strata if s.codim == most]
        if len(tops) != 1:
            raise InvalidInputError(
                f"no unique bottom stratum: {[s.name for s in tops]} all have {most} active constraints"
            )
        return tops[0]

    def constraint_values(self, x) -> np.ndarray:
        """:math:`\\phi_k(x)` for every constraint, shape (number of constraints,)."""
        x = self._point(x, "x")
        if self._phi_fun is None:
            return np.zeros(0)
        return np.array(self._phi_fun(x), dtype=float).reshape(-1)

    def active_at(self, x, tol: float = 1e-9) -> frozenset[int]:
        """Constraints with :math:`|\\phi_k(x)| \\le` ``tol``."""
        return frozenset(int(k) for k in np.where(np.abs(self.constraint_values(x)) <= tol)[0])

    def stratum_system(self, stratum: str | Stratum) -> DriftlessSystem:
        """The subsystem of a stratum as a :class:`DriftlessSystem` on the full state."""
        s = self.stratum(stratum)
        if not s.fields:
            raise InvalidInputError(f"stratum {s.name} has no fields")
        return DriftlessSystem(
            self.state, [f.expr for f in s.fields], [f.name for f in s.fields], self.state_names, s.name
        )

    def lie_derivative(self, field: Field | ca.SX, k: int, order: int = 1) -> ca.SX:
        """:math:`L_g^{order} \\phi_k` as an SX scalar."""
        g = field.expr if isinstance(field, Field) else as_column(field, self.n, "field")
        if not 0 <= k < len(self.constraints):
            raise InvalidInputError(f"constraint index {k} out of range 0..{len(self.constraints) - 1}")
        d = self.constraints[k]
        for _ in range(order):
            d = ca.simplify(ca.mtimes(ca.jacobian(d, self.state), g))
        return d

    # ------------------------------------------------------------- Defs 8, 9
    def _check_in(self, x0: np.ndarray, stratum: Stratum, tol: float = 1e-8) -> None:
        vals = self.constraint_values(x0)
        for k in sorted(stratum.active):
            if abs(vals[k]) > tol:
                raise InvalidInputError(
                    f"x0 is not in {stratum.name}: {self.constraint_names[k]}(x0) = {vals[k]:.3g} (must be 0)"
                )

    def classify_fields(
        self, stratum: str | Stratum, lower: str | Stratum | None = None, x0=None
    ) -> tuple[FieldClassification, ...]:
        """Definitions 8, 9 for every field of ``stratum`` relative to ``lower`` at ``x0``.

        Parameters
        ----------
        stratum : str or Stratum
        lower : str or Stratum, optional
            A stratum whose active set contains that of ``stratum`` (default: the
            bottom stratum).
        x0 : array_like, shape (n,), optional
            A point of ``lower`` (default ``initial_state``).

        Returns
        -------
        tuple of FieldClassification, in the order of the stratum's fields.
        """
        return self.classify_many([(stratum, lower)], x0)[0]

    def classify_many(self, requests, x0=None) -> list[tuple[FieldClassification, ...]]:
        """:meth:`classify_fields` for many ``(stratum, lower)`` requests at once.

        The iterated Lie derivatives :math:`L_g^j\\phi_k` are built by forward
        directional derivatives (:func:`casadi.jtimes`) and evaluated with one CasADi
        Function per order for all requests.
        """
        x = self._x0(x0)
        reqs = []
        for stratum, lower in requests:
            s = self.stratum(stratum)
            low = self.bottom_stratum if lower is None else self.stratum(lower)
            if not s.active <= low.active:
                raise InvalidInputError(
                    f"{low.name} is not a substratum of {s.name}: its active constraints "
                    f"{sorted(k + 1 for k in low.active)} must include {sorted(k + 1 for k in s.active)}"
                )
            reqs.append((s, low))
        todo = []
        for s, low in reqs:
            key = (s.name, low.name, x.tobytes())
            if key not in self._class_cache and key not in [t[2] for t in todo]:
                self._check_in(x, low)
                todo.append((s, low, key))
        if todo:
            self._classify_batch(todo, x)
        return [self._class_cache[(s.name, low.name, x.tobytes())] for s, low in reqs]

    def _relevant_rows(self, k: int, g: ca.SX) -> tuple[int, ...]:
        """Coordinates that :math:`L_g^j\\phi_k` can involve for any ``j``.

        Start from the coordinates :math:`\\phi_k` depends on and add those the
        corresponding rows of ``g`` depend on, until stable.  Two fields that agree on
        these rows have the same iterated Lie derivatives of :math:`\\phi_k`.
        """
        rows = set(self._phi_deps[k])
        sp = ca.jacobian(g, self.state).sparsity()
        deps = {j: set() for j in range(self.n)}
        for r, c in zip(*sp.get_triplet()):
            deps[r].add(c)
        while True:
            grown = rows.union(*(deps[j] for j in rows)) if rows else rows
            if grown == rows:
                return tuple(sorted(rows))
            rows = grown

    def _classify_batch(self, todo, x: np.ndarray) -> None:
        if not hasattr(self, "_phi_deps"):
            self._phi_deps = [
                tuple(j for j, d in enumerate(ca.which_depends(phi, self.state, 1, False)) if d)
                for phi in self.constraints
            ]
        xkey = x.tobytes()
        lie_cache = self._lie_cache.setdefault(xkey, {})
        # unique (k, relevant rows of g) -> index; every (request, field, k) points to one
        uniq: dict[tuple, int] = {}
        items: list[tuple[int, ca.SX]] = []  # (k, field expr)
        where: dict[tuple[int, int, int], tuple] = {}
        for r, (s, low, _) in enumerate(todo):
            for i, f in enumerate(s.fields):
                for k in sorted(low.active):
                    rows = self._relevant_rows(k, f.expr)
                    ukey = (k, rows, str(ca.vertcat(*[f.expr[j] for j in rows])) if rows else "")
                    where[(r, i, k)] = ukey
                    if ukey not in lie_cache and ukey not in uniq:
                        uniq[ukey] = len(items)
                        items.append((k, f.expr))
        tests: dict[tuple, LieDerivativeTest] = {}
        current: dict[tuple, ca.SX] = {}
        for ukey, idx in uniq.items():
            k, g = items[idx]
            d = ca.simplify(ca.jtimes(self.constraints[k], self.state, g))
            if d.is_zero():
                tests[ukey] = LieDerivativeTest(k, True, None, 0.0, "structural", self.lie_order)
            elif d.is_constant():
                tests[ukey] = LieDerivativeTest(k, False, 1, float(ca.DM(d)), "structural", self.lie_order)
            else:
                current[ukey] = d
        order = 1
        pts = sample_points(x, n_random=self.n_points, radius=self.radius, seed=self.seed)
        while current:
            keys = list(current)
            fun = ca.Function("lie_derivatives", [self.state], [ca.vertcat(*[current[q] for q in keys])])
            if order == 1:
                allv = np.array(fun.map(pts.shape[0])(pts.T), dtype=float).reshape(len(keys), pts.shape[0])
                vals = allv[:, 0]
                near = np.max(np.abs(allv), axis=1)
            else:
                vals = np.array(fun(x), dtype=float).reshape(-1)
                near = None
            if not np.all(np.isfinite(vals)):
                raise InvalidInputError(f"a Lie derivative of a constraint is not finite at x0 = {x.tolist()}")
            nxt: dict[tuple, ca.SX] = {}
            for j, (q, v) in enumerate(zip(keys, vals)):
                k, g = items[uniq[q]]
                if abs(v) > self.atol:
                    tests[q] = LieDerivativeTest(k, False, order, float(v), "iterated", self.lie_order)
                elif near is not None and np.isfinite(near[j]) and near[j] <= self.atol:
                    tests[q] = LieDerivativeTest(k, True, None, 0.0, "identically", self.lie_order)
                elif order >= self.lie_order:
                    tests[q] = LieDerivativeTest(k, True, None, 0.0, "iterated", self.lie_order)
                else:
                    d = ca.jtimes(current[q], self.state, g)
                    if d.is_zero():
                        tests[q] = LieDerivativeTest(k, True, None, 0.0, "structural", self.lie_order)
                    else:
                        nxt[q] = d
            current = nxt
            order += 1
        lie_cache.update(tests)
        for r, (s, low, key) in enumerate(todo):
            ks = sorted(low.active)
            out = []
            for i, f in enumerate(s.fields):
                ts = tuple(lie_cache[where[(r, i, k)]] for k in ks)
                breaks = frozenset(t.constraint for t in ts if not t.keeps)
                out.append(FieldClassification(f, s.name, low.name, not breaks, breaks, ts))
            self._class_cache[key] = tuple(out)

    def _classify_all(self, x: np.ndarray) -> None:
        """Classify every stratum relative to the bottom one in one batch."""
        b = self.bottom_stratum
        self.classify_many([(s, b) for s in self.strata], x)

    def classify(self, stratum: str | Stratum, lower: str | Stratum | None = None, x0=None) -> Classification:
        """``(moving_on, moving_off)`` fields of ``stratum`` relative to ``lower`` (Defs. 8, 9).

        See :meth:`classify_fields` for the parameters and the module docstring for
        the rule.  ``lower`` defaults to the bottom stratum.
        """
        fc = self.classify_fields(stratum, lower, x0)
        return Classification(
            tuple(c.field for c in fc if c.moving_on), tuple(c.field for c in fc if not c.moving_on)
        )

    # ----------------------------------------------------------- Corollary 1
    def _same(self, a: Field, b: Field) -> bool:
        return a.name == b.name and ca.simplify(a.expr - b.expr).is_zero()

    def _jacobian(self, f: Field) -> ca.SX:
        key = id(f.expr)
        hit = self._jac_cache.get(key)
        if hit is None or hit[0] is not f.expr:
            hit = (f.expr, ca.jacobian(f.expr, self.state))
            self._jac_cache[key] = hit
        return hit[1]

    def _bracket(self, f: Field, g: Field) -> ca.SX:
        """:math:`[f, g]` by eq. (A2), with the fields' Jacobians computed once."""
        jf, jg = self._jacobian(f), self._jacobian(g)
        if jf.nnz() == 0 and jg.nnz() == 0:
            return ca.SX.zeros(self.n, 1)
        return ca.simplify(ca.mtimes(jg, f.expr) - ca.mtimes(jf, g.expr))

    def pairs(self, x0=None) -> list[BracketPair]:
        """Every (moving-on, moving-off) pair of Corollary 1 with its bracket.

        For each stratum :math:`S` other than the bottom one :math:`S_b`: every
        moving-off field of :math:`S` (relative to :math:`S_b`) against every
        moving-on field of :math:`S_b` and of :math:`S`.  The bracket is
        :math:`[g_{on}, g_{off}]` (eq. A2), zero-tested structurally, else at ``x0``
        and ``n_points`` seeded points within ``radius`` of it.

        Returns
        -------
        list of BracketPair, stratum by stratum in the system's order.
        """
        x = self._x0(x0)
        key = x.tobytes()
        if key in self._pairs_cache:
            return list(self._pairs_cache[key])
        bottom = self.bottom_stratum
        self._classify_all(x)
        on_b, _ = self.classify(bottom, bottom, x)
        raw: list[tuple[str, Field, str, Field, ca.SX]] = []
        for s in self.strata:
            if s is bottom:
                continue
            on_s, off_s = self.classify(s, bottom, x)
            ons = [(f, bottom.name) for f in on_b]
            for f in on_s:
                if not any(self._same(f, g) for g, _ in ons):
                    ons.append((f, s.name))
            if not ons:
                continue
            on_mat = ca.horzcat(*[f.expr for f, _ in ons])
            on_jacs = ca.vertcat(*[self._jacobian(f) for f, _ in ons])
            for g in off_s:
                # [f, g] = dg/dx f - df/dx g (eq. A2) for every moving-on f at once
                both = ca.simplify(
                    ca.mtimes(self._jacobian(g), on_mat) - ca.reshape(ca.mtimes(on_jacs, g.expr), self.n, len(ons))
                )
                for j, (f, where) in enumerate(ons):
                    raw.append((s.name, f, where, g, both[:, j]))
        if not raw:
            self._pairs_cache[key] = ()
            return []
        tests = zero_tests(
            [r[4] for r in raw],
            self.state,
            x0=x,
            n_random=self.n_points,
            radius=self.radius,
            seed=self.seed,
            atol=self.atol,
            simplify=False,
        )
        fun = ca.Function("brackets", [self.state], [ca.horzcat(*[r[4] for r in raw])])
        at_x0 = np.array(fun(x), dtype=float).reshape(self.n, len(raw), order="F")
        out = [
            BracketPair(sname, bottom.name, f, where, g, br, t.is_zero, t, at_x0[:, j].copy())
            for j, ((sname, f, where, g, br), t) in enumerate(zip(raw, tests))
        ]
        self._pairs_cache[key] = tuple(out)
        return list(out)

    def noncommuting_pairs(self, x0=None) -> list[BracketPair]:
        """The pairs of :meth:`pairs` whose bracket is not zero (Corollary 1 fails on them)."""
        return [p for p in self.pairs(x0) if not p.commute]

    def switching_possible(self, x0=None) -> bool:
        """Whether Corollary 1 holds: every moving-off field commutes with every moving-on field."""
        return not self.noncommuting_pairs(x0)

    def check_switching(self, x0=None) -> None:
        """Raise :class:`SwitchingNotPossibleError` naming one non-commuting pair, if any."""
        bad = self.noncommuting_pairs(x0)
        if bad:
            p = bad[0]
            raise SwitchingNotPossibleError(
                f"Corollary 1 fails for {self.name or 'the system'} in stratum {p.stratum}: "
                f"moving-on {p.moving_on.name} ({p.on_stratum}) and moving-off {p.moving_off.name} "
                f"do not commute, {p.label} = {p.entries_str()} at x0 ({p.decided_by}); "
                f"{len(bad)} non-commuting pair(s) in all"
            )

    # ------------------------------------------------------------ eq. (17)
    def bottom_stratified_system(self, x0=None, *, commuting_only: bool = False) -> "BottomStratifiedSystem":
        """The bottom stratified system of eq. (17) (Algorithm 1, step 2).

        Its fields are the moving-on fields (relative to the bottom stratum) of every
        stratum, bottom first, then the strata in order, each restricted to the bottom
        stratum (duplicates, same name and same expression, kept once).  With
        ``commuting_only`` a moving-on field that fails to commute with some moving-off
        field is left out, as the sentence after eq. (17) asks.

        Returns
        -------
        BottomStratifiedSystem
        """
        x = self._x0(x0)
        bottom = self.bottom_stratum
        chosen: list[tuple[Field, str]] = []
        excluded: set[tuple[str, str]] = set()
        if commuting_only:
            excluded = {(p.on_stratum, p.moving_on.name) for p in self.noncommuting_pairs(x)}
        self._classify_all(x)
        order = [bottom] + [s for s in self.strata if s is not bottom]
        for s in order:
            on, _ = self.classify(s, bottom, x)
            for f in on:
                if (s.name, f.name) in excluded:
                    continue
                if any(self._same(f, g) for g, _ in chosen):
                    continue
                if any(f.name == g.name for g, _ in chosen):  # same name, different field
                    f = Field(f"{f.name}@{s.name}", f.expr, f.paper_name)
                chosen.append((f, s.name))
        if not chosen:
            raise SwitchingNotPossibleError(
                f"{self.name or 'the system'} has no moving-on field"
                + (" that commutes with every moving-off field" if commuting_only else "")
                + "; the bottom stratified system (eq. 17) would be empty"
            )
        return BottomStratifiedSystem(self, tuple(chosen), x)


def _cut_coordinates(system: StratifiedSystem, stratum: Stratum) -> dict[int, tuple[int, float]] | None:
    """For each active constraint ``phi_k = c x_j + d``: ``k -> (j, -d/c)``; ``None`` if one is not of that form."""
    x = system.state
    out: dict[int, tuple[int, float]] = {}
    used: set[int] = set()
    for k in sorted(stratum.active):
        phi = system.constraints[k]
        grad = ca.simplify(ca.jacobian(phi, x))
        nz = [j for j in range(system.n) if not grad[j].is_zero()]
        if len(nz) != 1 or not grad[nz[0]].is_constant():
            return None
        j = nz[0]
        c = float(ca.DM(grad[j]))
        rest = ca.simplify(phi - c * x[j])
        if not rest.is_constant() or j in used:
            return None
        used.add(j)
        out[k] = (j, -float(ca.DM(rest)) / c)
    return out


class BottomStratifiedSystem:
    r"""The bottom stratified system, eq. (17) of [HLP]_, on the reduced state of :math:`S_b`.

    When every active constraint of the bottom stratum is a coordinate constraint
    :math:`\phi_k = c\,x_j + d` (as :math:`\phi_k = z_k` in :math:`\Sigma_{fitted}`),
    those coordinates are cut ("one cuts some dimensions", after eq. 17) and set to
    their stratum value :math:`-d/c`.  Otherwise (as for :math:`\Sigma_f`, whose
    contact functions are implicit surface equations) the state is kept whole.

    Attributes
    ----------
    system : DriftlessSystem
        Fields restricted to the bottom stratum, on the reduced state.
    fields : tuple of Field
        The same fields as full-state expressions (before the cut).
    field_strata : tuple of str
        The stratum each field comes from.
    kept_indices, cut_indices : tuple of int
        0-based full-state indices kept / cut.
    cut_values : tuple of float
        Stratum values of the cut coordinates.
    parent : StratifiedSystem
    x0 : numpy.ndarray, shape (n,)
        The point the moving-on classification was made at.
    """

    def __init__(self, parent: StratifiedSystem, chosen: tuple[tuple[Field, str], ...], x0: np.ndarray):
        self.parent = parent
        self.x0 = x0
        self.stratum = parent.bottom_stratum
        self.fields = tuple(f for f, _ in chosen)
        self.field_strata = tuple(s for _, s in chosen)
        cut = _cut_coordinates(parent, self.stratum)
        cut = cut or {}
        self._cut_by_constraint = cut
        cut_idx = sorted(j for j, _ in cut.values())
        values = {j: v for j, v in cut.values()}
        self.cut_indices = tuple(cut_idx)
        self.cut_values = tuple(values[j] for j in cut_idx)
        self.kept_indices = tuple(j for j in range(parent.n) if j not in values)
        x = parent.state
        reduced = ca.vertcat(*[x[j] for j in self.kept_indices])
        subs_from = [x[j] for j in cut_idx]
        subs_to = [ca.SX(values[j]) for j in cut_idx]
        exprs = []
        for f in self.fields:
            e = f.expr
            if subs_from:
                e = ca.substitute([e], subs_from, subs_to)[0]
            exprs.append(ca.simplify(ca.vertcat(*[e[j] for j in self.kept_indices])))
        self.system = DriftlessSystem(
            reduced,
            exprs,
            [f.name for f in self.fields],
            [parent.state_names[j] for j in self.kept_indices],
            f"{parent.name} bottom stratified system ({self.stratum.name})".strip(),
        )

    def __repr__(self) -> str:
        return (
            f"BottomStratifiedSystem({self.stratum.name}: {self.system.m} fields on "
            f"{self.system.n} states, cut {[self.parent.state_names[j] for j in self.cut_indices]})"
        )

    def reduce(self, x_full) -> np.ndarray:
        """The reduced state (kept coordinates) of a full state, shape (n_reduced,)."""
        x = self.parent._point(x_full, "x_full")
        return x[list(self.kept_indices)].copy()

    def embed(self, x_reduced, x_full_template=None) -> np.ndarray:
        """A full state from a reduced one; cut coordinates set to their stratum value.

        Parameters
        ----------
        x_reduced : array_like, shape (n_reduced,)
        x_full_template : array_like, shape (n,), optional
            Starting full vector (default zeros); its kept coordinates are overwritten.

        Returns
        -------
        numpy.ndarray, shape (n,)
        """
        xr = np.asarray(x_reduced, dtype=float).reshape(-1)
        if xr.shape != (len(self.kept_indices),):
            raise InvalidInputError(
                f"x_reduced has {xr.size} entries; the bottom stratified system has {len(self.kept_indices)}"
            )
        out = np.zeros(self.parent.n) if x_full_template is None else self.parent._point(x_full_template, "x_full_template").copy()
        out[list(self.kept_indices)] = xr
        for j, v in zip(self.cut_indices, self.cut_values):
            out[j] = v
        return out

    def moving_off_field(self, constraint_index: int) -> Field:
        r"""A field of the full system whose flow leaves :math:`\phi_k = 0` (Definition 8).

        Searched among the strata where contact ``k`` is not active, among the fields
        classified moving off relative to the bottom stratum that break contact ``k``
        and no other; the one with the largest first-order :math:`L_g\phi_k(x_0)`
        (lifting outward) is returned, the first in the system's order on ties.
        For :math:`\Sigma_{fitted}` it is :math:`\partial/\partial z_k`, with
        :math:`L_g\phi_k = 1`.
        """
        p = self.parent
        k = constraint_index
        if k not in self.stratum.active:
            raise InvalidInputError(
                f"constraint {k} is not active in the bottom stratum {self.stratum.name}; "
                f"active: {sorted(self.stratum.active)}"
            )
        best: tuple[float, int, Field] | None = None
        rank = 0
        for s in p.strata:
            if k in s.active or not s.active <= self.stratum.active:
                continue
            for c in p.classify_fields(s, self.stratum, self.x0):
                rank += 1
                if c.moving_on or c.breaks != frozenset({k}):
                    continue
                t = next(t for t in c.tests if t.constraint == k)
                score = t.value if t.order == 1 else -np.inf
                if best is None or score > best[0]:
                    best = (score, rank, c.field)
        if best is None:
            raise InvalidInputError(f"no field of any stratum leaves contact {k} alone")
        return best[2]
