"""SymPy cross-check of the CasADi brackets (eq. A2 of [HLP]).

Two independent routes:
1. Every Corollary 1 pair of palm, palm_so3 and fitted: the models' fields are rebuilt in
   SymPy from the CasADi graphs (stratopt.lie.sympy_backend.sx_to_sympy), differentiated
   by SymPy, and the brackets compared with CasADi's at the initial grasp and at seeded
   points near it.  Tolerance 1e-10: both sides evaluate the same closed forms in double
   precision (entries O(1), rounding ~1e-15); the so3 chart's series/closed-form switch
   is exercised on both sides of |theta|^2 = 1e-2 by the points (box half-width 0.1).
2. Sigma_f (paper chart, eqs. 19, 21) written directly in SymPy, without CasADi: the
   brackets of the proof of Proposition 1, exactly (rational arithmetic).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from stratopt.lie import sample_points
from stratopt.lie.sympy_backend import sx_to_sympy, sympy_lie_bracket, sympy_symbols
from stratopt.strata import fitted_system, palm_system
from stratopt.strata.analysis import PAPER_PROP1_CLAIM, proposition1_brackets


@pytest.mark.parametrize("make", [lambda: palm_system(), lambda: palm_system(chart="so3"), lambda: fitted_system()], ids=["palm", "palm_so3", "fitted"])
def test_every_pair_bracket_agrees_with_sympy(make):
    S = make()
    syms = sympy_symbols(S.state)
    pairs = S.pairs()
    conv: dict[int, tuple[sp.Matrix, sp.Matrix]] = {}
    xs = sp.Matrix(syms)

    def to_sp(f):
        # the field and its SymPy Jacobian, once per field
        if id(f.expr) not in conv:
            m = sx_to_sympy(f.expr, S.state, syms)
            conv[id(f.expr)] = (m, m.jacobian(xs))
        return conv[id(f.expr)]

    def bracket(f, g):  # eq. (A2), as sympy_lie_bracket but with the cached Jacobians
        (fm, fj), (gm, gj) = to_sp(f), to_sp(g)
        return gj * fm - fj * gm

    sym_brackets = [bracket(p.moving_on, p.moving_off) for p in pairs]
    f_sp = sp.lambdify([syms], sp.Matrix.hstack(*sym_brackets), modules="numpy", cse=True)
    f_ca = ca.Function("b", [S.state], [ca.horzcat(*[p.bracket for p in pairs])])
    for x in sample_points(S.initial_state, n_random=3, radius=0.1, seed=11):
        a = np.array(f_sp(x), dtype=float)
        b = np.array(f_ca(x), dtype=float)
        assert np.allclose(a, b, atol=1e-10, rtol=0), np.max(np.abs(a - b))
    # and at x0 the stored values agree too
    a0 = np.array(f_sp(S.initial_state), dtype=float)
    assert np.allclose(a0, np.stack([p.bracket_at_x0 for p in pairs], axis=1), atol=1e-10, rtol=0)


def test_sympy_conversion_handles_the_so3_chart_branches():
    S = palm_system(chart="so3")
    syms = sympy_symbols(S.state)
    w = S.bottom_stratum.field("w_o1").expr
    w_sp = sx_to_sympy(w, S.state, syms)
    assert w_sp.has(sp.Piecewise)
    f = sp.lambdify([syms], w_sp, modules="numpy")
    F = ca.Function("w", [S.state], [w])
    for th in ([0, 0, 0], [0.01, 0.02, -0.03], [0.4, -0.2, 0.3]):
        x = S.initial_state.copy()
        x[3:6] = th
        assert np.allclose(np.array(f(x), dtype=float).ravel(), np.array(F(x)).ravel(), atol=1e-12)


def _sympy_sigma_f():
    """Sigma_f of eqs. (19), (21) written directly in SymPy: state (p_o, theta, p_1..p_4)."""
    x = sp.symbols("x1:19", real=True)
    tips = [sp.Matrix(x[6 + 3 * i : 9 + 3 * i]) for i in range(4)]
    e = [sp.Matrix([1, 0, 0]), sp.Matrix([0, 1, 0]), sp.Matrix([0, 0, 1])]
    zero = sp.zeros(3, 1)

    def col(blocks):
        return sp.Matrix.vstack(*blocks)

    # f_k: omega_o columns of S_1234 (eq. 26): e_k on theta, [-p_i x] e_k = e_k x p_i on tip i
    f = [col([zero, e[k]] + [e[k].cross(p) for p in tips]) for k in range(3)]
    # g_j: free fingertip 1 of S_234 (eq. 21 / 27): e_j on p_1
    g = [col([zero, zero, e[j], zero, zero, zero]) for j in range(3)]
    return x, f, g


def test_proposition1_brackets_from_an_independent_sympy_model():
    x, f, g = _sympy_sigma_f()
    computed = {
        "[f2,g1]": sympy_lie_bracket(f[1], g[0], x),
        "[f3,g2]": sympy_lie_bracket(f[2], g[1], x),
        "[f1,g3]": sympy_lie_bracket(f[0], g[2], x),
    }
    entries = {k: tuple((i + 1, float(v)) for i, v in enumerate(sp.simplify(b)) if v != 0) for k, b in computed.items()}
    assert entries == {"[f2,g1]": ((9, 1.0),), "[f3,g2]": ((7, 1.0),), "[f1,g3]": ((8, 1.0),)}
    # the same as the CasADi model's, and two of the three differ from the printed e_9
    ours = {b.label: b.entries for b in proposition1_brackets(palm_system())}
    assert ours == entries
    assert [entries[k] == v for k, v in PAPER_PROP1_CLAIM.items()] == [True, False, False]
