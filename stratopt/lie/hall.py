r"""P. Hall basis of the free Lie algebra, Definition 13 of [HLP]_ (after [LS91]_).

Elements are ordered by degree (eq. A4) and, within a degree, by the order in which
they are generated.  A bracket :math:`[B_i, B_j]` belongs to the basis iff

1. :math:`B_i, B_j \in H` and :math:`B_i < B_j`, and
2. :math:`B_j` is a generator, or :math:`B_j = [B_l, B_r]` with :math:`B_l \le B_i`.

Condition 2 is the standard P. Hall condition.  Definition 13 as printed in [HLP]_
says ":math:`B_l \le B_r`" instead, which holds for every basis element and so admits
dependent brackets: for two generators it gives 4 elements of degree 4 where Witt's
formula gives 3.  ``rule="as_printed"`` reproduces the printed rule so that a test can
show the disagreement; everything else uses the standard rule.

The number of elements of degree :math:`k` over :math:`m` generators is Witt's formula

.. math:: \dim L_k = \frac{1}{k} \sum_{d \mid k} \mu(d)\, m^{k/d}.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from stratopt.errors import InvalidInputError
from stratopt.lie.brackets import BracketTree

__all__ = ["HallElement", "HallBasis", "hall_basis", "witt_dimension", "mobius"]


@dataclass(frozen=True)
class HallElement:
    """One element :math:`B_i` of a P. Hall basis.

    Attributes
    ----------
    index : int
        Position in the basis (0-based), i.e. the order ``<`` of Definition 13.
    degree : int
        l(B_i) of eq. (A4).
    tree : BracketTree
        The bracket as a tree over generator indices, e.g. ``(0, (0, 1))``.
    left, right : int or None
        Basis indices of the factors when ``B_i = [B_left, B_right]``; ``None`` for a generator.
    generator : int or None
        The generator index when ``degree == 1``.
    label : str
        Readable form with the generator names, e.g. ``[f1,[f1,f2]]``.
    """

    index: int
    degree: int
    tree: BracketTree
    left: int | None
    right: int | None
    generator: int | None
    label: str


class HallBasis(Sequence):
    """An ordered P. Hall basis up to a maximal degree (a read-only sequence of :class:`HallElement`)."""

    def __init__(self, elements: Sequence[HallElement], generator_names: Sequence[str], max_degree: int):
        self._elements = tuple(elements)
        self.generator_names = tuple(generator_names)
        self.max_degree = max_degree

    def __getitem__(self, i):  # type: ignore[override]
        return self._elements[i]

    def __len__(self) -> int:
        return len(self._elements)

    def __repr__(self) -> str:
        return f"HallBasis(m={len(self.generator_names)}, max_degree={self.max_degree}, size={len(self)})"

    def of_degree(self, k: int) -> tuple[HallElement, ...]:
        """The elements of degree ``k``, in basis order."""
        return tuple(e for e in self._elements if e.degree == k)

    def counts(self) -> list[int]:
        """Number of elements of degree 1..max_degree."""
        return [len(self.of_degree(k)) for k in range(1, self.max_degree + 1)]


def hall_basis(
    generators: int | Sequence[str],
    max_degree: int,
    *,
    rule: Literal["p_hall", "as_printed"] = "p_hall",
) -> HallBasis:
    """P. Hall basis (Definition 13) over ``generators`` up to degree ``max_degree``.

    Parameters
    ----------
    generators : int or sequence of str
        Either the number of generators ``m`` (named ``g1..gm``) or their names.
    max_degree : int
        Largest degree l(B) to include (>= 1).
    rule : {"p_hall", "as_printed"}
        ``"p_hall"``: the standard condition :math:`B_l \\le B_i`; ``"as_printed"``:
        Definition 13's printed condition :math:`B_l \\le B_r` (not a basis, kept to
        document the paper's slip).

    Returns
    -------
    HallBasis
    """
    if isinstance(generators, int):
        if generators < 1:
            raise InvalidInputError(f"need at least one generator, got {generators}")
        names = [f"g{i + 1}" for i in range(generators)]
    else:
        names = [str(s) for s in generators]
        if not names:
            raise InvalidInputError("need at least one generator name")
        if len(set(names)) != len(names):
            raise InvalidInputError(f"generator names must be distinct, got {names}")
    if not isinstance(max_degree, int) or max_degree < 1:
        raise InvalidInputError(f"max_degree must be an integer >= 1, got {max_degree!r}")
    if rule not in ("p_hall", "as_printed"):
        raise InvalidInputError(f"unknown rule {rule!r}; allowed: 'p_hall', 'as_printed'")

    elements: list[HallElement] = [
        HallElement(index=i, degree=1, tree=i, left=None, right=None, generator=i, label=name)
        for i, name in enumerate(names)
    ]
    for k in range(2, max_degree + 1):
        new: list[HallElement] = []
        for bi in elements:
            for bj in elements:
                if bi.degree + bj.degree != k or not bi.index < bj.index:
                    continue
                if bj.degree > 1:
                    left = elements[bj.left]  # type: ignore[index]
                    right = elements[bj.right]  # type: ignore[index]
                    ok = left.index <= (bi.index if rule == "p_hall" else right.index)
                    if not ok:
                        continue
                new.append(
                    HallElement(
                        index=len(elements) + len(new),
                        degree=k,
                        tree=(bi.tree, bj.tree),
                        left=bi.index,
                        right=bj.index,
                        generator=None,
                        label=f"[{bi.label},{bj.label}]",
                    )
                )
        elements.extend(new)
    return HallBasis(elements, names, max_degree)


def mobius(n: int) -> int:
    """Möbius function mu(n)."""
    if n < 1:
        raise InvalidInputError(f"mobius needs n >= 1, got {n}")
    result, p, m = 1, 2, n
    while p * p <= m:
        if m % p == 0:
            m //= p
            if m % p == 0:
                return 0
            result = -result
        p += 1
    if m > 1:
        result = -result
    return result


def witt_dimension(m: int, k: int) -> int:
    r"""Witt's formula: dimension of the degree-``k`` part of the free Lie algebra on ``m`` generators."""
    if m < 1 or k < 1:
        raise InvalidInputError(f"witt_dimension needs m >= 1 and k >= 1, got m={m}, k={k}")
    total = sum(mobius(d) * m ** (k // d) for d in range(1, k + 1) if k % d == 0)
    return total // k
