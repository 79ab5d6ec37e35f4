r"""The free nilpotent Lie algebra and group of step :math:`r` on :math:`m` generators.

This is the formal setting of Algorithm 4 (Appendix of [HLP]_, after [LS91]_ and
[Sus92]_): the formal equation (A6) :math:`\dot S = S\,(v_1 B_1 + \dots)` lives on the
group of this module, its solution is written as the product of exponentials (A7)
:math:`S = e^{h_1 B_1} \cdots e^{h_z B_z}` in the P. Hall basis, and the back
substitution of Step 4 is a word of generator flows whose product equals :math:`S`.

Representation
--------------
Elements are *truncated tensors*: noncommutative polynomials in the letters
:math:`X_1, \dots, X_m` up to degree :math:`r`, stored as a list ``[a_0, ..., a_r]``
where ``a_k`` is a flat array of length :math:`m^k` (the coefficient of the word
:math:`X_{i_1} \cdots X_{i_k}` sits at index :math:`i_1 m^{k-1} + \dots + i_k`).
Products, ``exp`` and ``log`` are finite series, so every identity here is exact up
to floating-point rounding; no approximation enters.

Conventions (they fix the signs everywhere else)
------------------------------------------------
* The bracket is the commutator :math:`[a, b] = ab - ba`.  Sending the letter
  :math:`X_i` to the field :math:`g_i` acting on functions as a derivation sends this
  commutator to the bracket (A2) :math:`[g_1, g_2] = \partial g_2/\partial x\, g_1
  - \partial g_1/\partial x\, g_2`.
* A product is read left to right *in the order applied*:
  :math:`e^{t_1 X_{i_1}} e^{t_2 X_{i_2}}` means "flow :math:`g_{i_1}` for :math:`t_1`,
  then flow :math:`g_{i_2}` for :math:`t_2`", because
  :math:`\varphi(\Phi^{t_2}_{g_{i_2}} \circ \Phi^{t_1}_{g_{i_1}}(x)) =
  (e^{t_1 X_{i_1}} e^{t_2 X_{i_2}} \varphi)(x)`.
  This is also why (A6) reads :math:`\dot S = S V` and why the first factor of (A7) is
  the first flow.
* With these conventions the group commutator word
  :math:`e^{\epsilon X_1} e^{\epsilon X_2} e^{-\epsilon X_1} e^{-\epsilon X_2}` (flows
  :math:`g_1, g_2, -g_1, -g_2`, in that order, as in (A3)/(A10)) has logarithm
  :math:`\epsilon^2 [X_1, X_2] + O(\epsilon^3)`.

References
----------
.. [LS91] G. Lafferriere, H. J. Sussmann, "Motion planning for controllable systems
   without drift", ICRA 1991.
.. [Sus92] H. J. Sussmann, "New differential geometric methods in nonholonomic path
   finding", 1992.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from math import factorial

import numpy as np

from stratopt.errors import InvalidInputError
from stratopt.lie.hall import HallBasis, hall_basis

__all__ = ["FreeNilpotentAlgebra", "Word"]

#: A word of generator flows, in the order applied: ``[(generator, time), ...]``.
Word = list[tuple[int, float]]

Tensor = list[np.ndarray]


class FreeNilpotentAlgebra:
    r"""Truncated tensor algebra over :math:`m` letters to degree :math:`r`, with its P. Hall basis.

    Parameters
    ----------
    m : int
        Number of generators (the original fields of the system).
    r : int
        Step (truncation degree): products of more than ``r`` letters are zero.

    Attributes
    ----------
    basis : HallBasis
        The P. Hall basis :math:`B_1 < \dots < B_z` up to degree ``r``.
    z : int
        Its size (the dimension of the free nilpotent Lie algebra).
    degrees : numpy.ndarray of int, shape (z,)
    structure : numpy.ndarray of int, shape (z, z, z)
        ``structure[a, b, c]`` is the coefficient of :math:`B_c` in :math:`[B_a, B_b]`
        (zero when the degrees add up to more than ``r``); integers, as for any Hall basis.
    """

    def __init__(self, m: int, r: int):
        if not isinstance(m, (int, np.integer)) or m < 1:
            raise InvalidInputError(f"number of generators must be an integer >= 1, got {m!r}")
        if not isinstance(r, (int, np.integer)) or r < 1:
            raise InvalidInputError(f"step r must be an integer >= 1, got {r!r}")
        self.m = int(m)
        self.r = int(r)
        self.basis: HallBasis = hall_basis(self.m, self.r)
        self.z = len(self.basis)
        self.degrees = np.array([e.degree for e in self.basis], dtype=int)
        # Expansion of each Hall element as a homogeneous tensor of its degree.
        self._expansion: list[np.ndarray] = []
        for e in self.basis:
            if e.degree == 1:
                v = np.zeros(self.m)
                v[e.generator] = 1.0
            else:
                a = self._homogeneous(e.left)
                b = self._homogeneous(e.right)
                v = np.outer(a, b).ravel() - np.outer(b, a).ravel()
            self._expansion.append(v)
        # Per degree: the matrix whose columns are the expansions, and a solver for coordinates.
        self._of_degree: dict[int, np.ndarray] = {}
        self._coord_solver: dict[int, np.ndarray] = {}
        for k in range(1, self.r + 1):
            idx = np.flatnonzero(self.degrees == k)
            self._of_degree[k] = idx
            E = np.stack([self._expansion[i] for i in idx], axis=1)
            self._coord_solver[k] = np.linalg.pinv(E)
            self._check_independent(E, k)
        self._E = {k: np.stack([self._expansion[i] for i in self._of_degree[k]], axis=1)
                   for k in range(1, self.r + 1)}
        self.structure = self._structure_constants()
        self._ad = [self.structure[a].T.astype(float) for a in range(self.z)]

    # ------------------------------------------------------------------ tensors
    def _homogeneous(self, i: int) -> np.ndarray:
        return self._expansion[i]

    @staticmethod
    def _check_independent(E: np.ndarray, k: int) -> None:
        s = np.linalg.svd(E, compute_uv=False)
        if s.size and s[-1] < 1e-9 * max(1.0, s[0]):
            raise AssertionError(f"Hall elements of degree {k} are dependent (internal error)")

    def zero(self) -> Tensor:
        """The zero tensor."""
        return [np.zeros(self.m**k) for k in range(self.r + 1)]

    def one(self) -> Tensor:
        """The unit (the identity of the group)."""
        t = self.zero()
        t[0][0] = 1.0
        return t

    def mul(self, a: Tensor, b: Tensor) -> Tensor:
        """Truncated product :math:`ab` (degrees above ``r`` dropped)."""
        out = self.zero()
        for i in range(self.r + 1):
            if not a[i].any():
                continue
            for j in range(self.r + 1 - i):
                if b[j].any():
                    out[i + j] += np.outer(a[i], b[j]).ravel()
        return out

    def add(self, a: Tensor, b: Tensor, alpha: float = 1.0) -> Tensor:
        """:math:`a + \\alpha b`."""
        return [x + alpha * y for x, y in zip(a, b)]

    def scale(self, a: Tensor, alpha: float) -> Tensor:
        """:math:`\\alpha a`."""
        return [alpha * x for x in a]

    def bracket(self, a: Tensor, b: Tensor) -> Tensor:
        """Commutator :math:`ab - ba`."""
        return self.add(self.mul(a, b), self.mul(b, a), -1.0)

    def exp(self, x: Tensor) -> Tensor:
        """:math:`e^x` for ``x`` without constant term (a finite series)."""
        if abs(x[0][0]) > 0:
            raise InvalidInputError("exp is taken of elements with zero constant term")
        out = self.one()
        power = self.one()
        for j in range(1, self.r + 1):
            power = self.mul(power, x)
            out = self.add(out, power, 1.0 / factorial(j))
        return out

    def log(self, g: Tensor) -> Tensor:
        """:math:`\\log g` for ``g`` with constant term 1 (a finite series)."""
        if abs(g[0][0] - 1.0) > 1e-12:
            raise InvalidInputError(f"log is taken of elements with constant term 1, got {g[0][0]}")
        y = [x.copy() for x in g]
        y[0][0] = 0.0
        out = self.zero()
        power = self.one()
        for j in range(1, self.r + 1):
            power = self.mul(power, y)
            out = self.add(out, power, (-1.0) ** (j + 1) / j)
        return out

    def inverse(self, g: Tensor) -> Tensor:
        """Inverse of a group element (constant term 1)."""
        y = [x.copy() for x in g]
        y[0][0] = 0.0
        out = self.one()
        power = self.one()
        for j in range(1, self.r + 1):
            power = self.mul(power, y)
            out = self.add(out, power, (-1.0) ** j)
        return out

    def distance(self, a: Tensor, b: Tensor) -> float:
        """Max-abs difference of all coefficients."""
        return float(max(np.max(np.abs(x - y)) if x.size else 0.0 for x, y in zip(a, b)))

    # -------------------------------------------------------------- Hall basis
    def element(self, i: int) -> Tensor:
        """The Hall element :math:`B_i` as a (homogeneous) tensor."""
        t = self.zero()
        t[self.degrees[i]] = self._expansion[i].copy()
        return t

    def lie(self, coords: Sequence[float] | np.ndarray) -> Tensor:
        r"""The Lie element :math:`\sum_i c_i B_i` for coordinates ``c`` of shape (z,)."""
        c = np.asarray(coords, dtype=float).reshape(-1)
        if c.shape != (self.z,):
            raise InvalidInputError(f"{c.size} coordinates for a basis of size {self.z}")
        t = self.zero()
        for i in np.flatnonzero(c):
            t[self.degrees[i]] += c[i] * self._expansion[i]
        return t

    def coordinates(self, x: Tensor, *, check: float | None = 1e-9) -> np.ndarray:
        r"""Coordinates of a Lie element in the Hall basis (first kind), shape (z,).

        ``check`` bounds the residual of the least-squares solve relative to the size
        of ``x``; a larger residual means ``x`` is not a Lie element (``None``: no check).
        """
        c = np.zeros(self.z)
        for k in range(1, self.r + 1):
            if not x[k].any():
                continue
            idx = self._of_degree[k]
            ck = self._coord_solver[k] @ x[k]
            if check is not None:
                res = np.max(np.abs(self._E[k] @ ck - x[k]))
                if res > check * max(1.0, float(np.max(np.abs(x[k])))):
                    raise InvalidInputError(
                        f"degree-{k} part is not a Lie element (residual {res:.2e})"
                    )
            c[idx] = ck
        return c

    def _structure_constants(self) -> np.ndarray:
        z = self.z
        C = np.zeros((z, z, z), dtype=np.int64)
        for a in range(z):
            for b in range(z):
                d = self.degrees[a] + self.degrees[b]
                if d > self.r or a == b:
                    continue
                ea, eb = self._expansion[a], self._expansion[b]
                br = np.outer(ea, eb).ravel() - np.outer(eb, ea).ravel()
                idx = self._of_degree[d]
                ck = self._coord_solver[d] @ br
                rounded = np.rint(ck)
                if np.max(np.abs(ck - rounded)) > 1e-8 or np.max(
                    np.abs(self._E[d] @ rounded - br)
                ) > 1e-8:
                    raise AssertionError("non-integer Hall structure constants (internal error)")
                C[a, b, idx] = rounded.astype(np.int64)
        return C

    def bracket_coordinates(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Hall coordinates of the bracket of two Lie elements given by coordinates (z,)."""
        return np.einsum("i,j,ijk->k", a, b, self.structure.astype(float))

    # ------------------------------------------------------------------ groups
    def exp_generator(self, i: int, t: float) -> Tensor:
        r""":math:`e^{t X_i}`."""
        if not 0 <= i < self.m:
            raise InvalidInputError(f"generator index {i} out of range 0..{self.m - 1}")
        out = self.zero()
        out[0][0] = 1.0
        idx = 0
        for k in range(1, self.r + 1):
            idx = idx * self.m + i
            out[k][idx] = t**k / factorial(k)
        return out

    def word_element(self, word: Iterable[tuple[int, float]]) -> Tensor:
        r"""The group element :math:`e^{t_1 X_{i_1}} e^{t_2 X_{i_2}} \cdots` of a word (order applied)."""
        g = self.one()
        for i, t in word:
            g = self.mul(g, self.exp_generator(int(i), float(t)))
        return g

    def second_kind(self, h: Sequence[float] | np.ndarray) -> Tensor:
        r"""The product (A7) :math:`e^{h_1 B_1} e^{h_2 B_2} \cdots e^{h_z B_z}` (``h`` of shape (z,))."""
        h = np.asarray(h, dtype=float).reshape(-1)
        if h.shape != (self.z,):
            raise InvalidInputError(f"{h.size} Hall coordinates for a basis of size {self.z}")
        g = self.one()
        for i in range(self.z):
            if h[i] != 0.0:
                g = self.mul(g, self.exp(self.scale(self.element(i), h[i])))
        return g

    def forward_coordinates(self, g: Tensor) -> np.ndarray:
        r"""Forward Hall coordinates :math:`h` with :math:`g = e^{h_1 B_1} \cdots e^{h_z B_z}`, shape (z,).

        Peeling from the left: once the factors of degree below :math:`d` are removed,
        the degree-:math:`d` part of the logarithm of what is left is exactly
        :math:`\sum_{l(B_k)=d} h_k B_k` (every bracket of the remaining factors has a
        higher degree), so the coordinates are read off degree by degree.
        """
        h = np.zeros(self.z)
        rem = g
        for i in range(self.z):
            x = self.log(rem)
            d = self.degrees[i]
            col = np.flatnonzero(self._of_degree[d] == i)[0]
            h[i] = (self._coord_solver[d] @ x[d])[col]
            if h[i] != 0.0:
                rem = self.mul(self.exp(self.scale(self.element(i), -h[i])), rem)
        return h

    # ------------------------------------------------------------- CFS, (A8-A9)
    def cfs_matrix(self, h: Sequence[float] | np.ndarray) -> np.ndarray:
        r"""Matrix :math:`A(h)` of the forward Chen–Fliess–Sussmann equation :math:`A(h)\,\dot h = v`.

        Differentiating (A7) and using (A6) :math:`S^{-1}\dot S = \sum_i v_i B_i`:

        .. math:: \sum_k \dot h_k\, \mathrm{Ad}_{e^{-h_z B_z}} \cdots
                  \mathrm{Ad}_{e^{-h_{k+1} B_{k+1}}} B_k = \sum_i v_i B_i,
                  \qquad \mathrm{Ad}_{e^{-hB}} = e^{-h\, \mathrm{ad}_B},

        so column :math:`k` of :math:`A` holds the Hall coordinates of the transported
        :math:`B_k`.  :math:`A` is unit lower triangular (the transport adds only
        brackets of higher degree); at degree 2 it gives (A8)–(A9), at degree 3 and
        above it has the extra terms that (A9) as printed omits (see ``docs/planners.md``).

        Returns
        -------
        numpy.ndarray, shape (z, z)
        """
        h = np.asarray(h, dtype=float).reshape(-1)
        z = self.z
        A = np.zeros((z, z))
        P = np.eye(z)  # exp(-h_z ad_z) ... exp(-h_{k+1} ad_{k+1})
        for k in range(z - 1, -1, -1):
            A[:, k] = P[:, k]
            if h[k] != 0.0:
                P = P @ self._exp_ad(k, -h[k])
        return A

    def _exp_ad(self, k: int, t: float) -> np.ndarray:
        M = t * self._ad[k]
        out = np.eye(self.z)
        term = np.eye(self.z)
        for j in range(1, self.r):
            term = term @ M / j
            if not term.any():
                break
            out = out + term
        return out

    def cfs_rhs_batch(self, h: np.ndarray, v: np.ndarray) -> np.ndarray:
        r""":meth:`cfs_rhs` for a batch of points: ``h`` and ``v`` of shape (N, z); returns (N, z)."""
        h = np.asarray(h, dtype=float)
        v = np.asarray(v, dtype=float)
        N, z = h.shape
        if self.r == 1:
            return v.copy()
        if not hasattr(self, "_ad_powers"):
            pw = []
            for k in range(z):
                terms = [np.eye(z)]
                for j in range(1, self.r):
                    terms.append(terms[-1] @ self._ad[k] / j)
                pw.append(np.stack(terms))  # (r, z, z): ad^j / j!
            self._ad_powers = pw
        A = np.empty((N, z, z))
        P = np.broadcast_to(np.eye(z), (N, z, z)).copy()
        for k in range(z - 1, -1, -1):
            A[:, :, k] = P[:, :, k]
            hk = h[:, k]
            if np.any(hk != 0.0) and self._ad[k].any():
                powers = (-hk)[:, None] ** np.arange(self.r)[None, :]  # (N, r)
                E = np.einsum("nj,jab->nab", powers, self._ad_powers[k])
                P = P @ E
        hd = v.copy()
        for k in range(z):
            if k:
                hd[:, k] -= np.einsum("nl,nl->n", A[:, k, :k], hd[:, :k])
        return hd

    def cfs_rhs(self, h: np.ndarray, v: np.ndarray) -> np.ndarray:
        r""":math:`\dot h` of the forward CFS equation for fictitious inputs ``v`` (both shape (z,))."""
        A = self.cfs_matrix(h)
        # unit lower triangular: forward substitution
        hd = np.array(v, dtype=float)
        for k in range(self.z):
            hd[k] -= A[k, :k] @ hd[:k]
        return hd

    # --------------------------------------------------- Step 4, exact words
    def bracket_word(self, i: int, c: float) -> Word:
        r"""A word whose element has logarithm :math:`c B_i` + terms of degree above :math:`l(B_i)`.

        Generators: ``[(g, c)]``.  A bracket :math:`B_i = [B_j, B_k]` of degree
        :math:`d`: the group commutator :math:`P Q P^{-1} Q^{-1}` of the words for
        :math:`a B_j` and :math:`b B_k` with :math:`a = \mathrm{sgn}(c)|c|^{l(B_j)/d}`,
        :math:`b = |c|^{l(B_k)/d}` (so :math:`ab = c`); its logarithm is
        :math:`ab[B_j, B_k]` plus brackets of higher degree.  For :math:`B_i = [X_1, X_2]`
        this is the word of (A10): :math:`g_1, g_2, -g_1, -g_2` for time
        :math:`\sqrt{c}` each.
        """
        e = self.basis[i]
        if e.degree == 1:
            return [(int(e.generator), float(c))] if c != 0.0 else []
        if c == 0.0:
            return []
        d = e.degree
        dj, dk = self.degrees[e.left], self.degrees[e.right]
        a = np.sign(c) * abs(c) ** (dj / d)
        b = abs(c) ** (dk / d)
        P = self.bracket_word(e.left, a)
        Q = self.bracket_word(e.right, b)
        return P + Q + invert_word(P) + invert_word(Q)

    def realise(
        self,
        target: Tensor,
        *,
        start_degree: int = 1,
        skip: frozenset[int] = frozenset(),
        threshold: float = 0.0,
    ) -> Word:
        r"""A word of generator flows whose group element equals ``target`` (exactly, in the group).

        Graded construction: with :math:`R = ` target, for :math:`d = 1, \dots, r` read
        the degree-:math:`d` Hall coordinates :math:`c` of :math:`\log R` (the lower ones
        are already zero), append for each :math:`c_k \ne 0` the :meth:`bracket_word`
        :math:`W_k` and replace :math:`R \leftarrow W_k^{-1} R`.  Removing :math:`W_k`
        cancels :math:`c_k B_k` and changes only degrees above :math:`d`; after degree
        :math:`r` nothing is left, so the word's product is the target.

        Parameters
        ----------
        target : truncated tensor with constant term 1
        start_degree : int
            First degree at which ``log(target)`` may be nonzero.
        skip : frozenset of int
            Hall indices whose span is an ideal acting trivially (fields that vanish
            identically); their components are not realised, i.e. the word equals the
            target modulo that ideal.
        threshold : float
            Components with ``|c_k| <= threshold`` are treated as zero.

        Returns
        -------
        Word
            ``[(generator, time), ...]`` in the order applied, merged.
        """
        word: Word = []
        R = target
        for d in range(start_degree, self.r + 1):
            x = self.log(R)
            idx = self._of_degree[d]
            cd = self._coord_solver[d] @ x[d]
            for col, i in enumerate(idx):
                if int(i) in skip or abs(cd[col]) <= threshold:
                    continue
                W = self.bracket_word(int(i), float(cd[col]))
                word.extend(W)
                R = self.mul(self.word_element(invert_word(W)), R)
        return merge_word(word)


def invert_word(word: Sequence[tuple[int, float]]) -> Word:
    """The inverse word: reversed, times negated."""
    return [(i, -t) for i, t in reversed(word)]


def merge_word(word: Iterable[tuple[int, float]], zero: float = 0.0) -> Word:
    """Merge consecutive flows of the same generator and drop times ``|t| <= zero`` (exact in the group)."""
    out: Word = []
    for i, t in word:
        i, t = int(i), float(t)
        if out and out[-1][0] == i:
            t += out.pop()[1]
        if abs(t) > zero:
            out.append((i, t))
    return out
