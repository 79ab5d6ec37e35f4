r"""SymPy mirror of the bracket engine, for independent cross-checks and timing.

:func:`sx_to_sympy` walks a CasADi SX expression graph and rebuilds it with SymPy
(``if_else`` becomes :class:`sympy.Piecewise`), so that a model built once in CasADi
can be differentiated a second, independent way.  :func:`sympy_lie_bracket` is eq.
(A2) of [HLP]_ with :meth:`sympy.Matrix.jacobian`.

SymPy is a test/benchmark dependency; it is imported lazily.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from stratopt.errors import InvalidInputError

__all__ = ["sx_to_sympy", "sympy_symbols", "sympy_lie_bracket"]


def sympy_symbols(x: ca.SX, names: Sequence[str] | None = None):
    """SymPy symbols (real) matching the entries of the SX column ``x``."""
    import sympy as sp

    x = ca.SX(x)
    labels = list(names) if names is not None else [str(x[i]) for i in range(x.numel())]
    return [sp.Symbol(lbl.replace(",", "_"), real=True) for lbl in labels]


def sx_to_sympy(expr: ca.SX, x: ca.SX, symbols: Sequence) -> "object":
    """Rebuild ``expr`` (any shape) as a :class:`sympy.Matrix` over ``symbols``.

    Parameters
    ----------
    expr : casadi.SX
        Expression of the symbols in ``x``.
    x : casadi.SX, shape (n, 1)
        Purely symbolic column.
    symbols : sequence of sympy.Symbol, length n
        The SymPy symbols standing for the entries of ``x``.

    Returns
    -------
    sympy.Matrix with the shape of ``expr``.

    Raises
    ------
    InvalidInputError
        If the graph uses an operation this converter does not know.
    """
    import sympy as sp

    x = ca.SX(x)
    if x.numel() != len(symbols):
        raise InvalidInputError(f"{len(symbols)} sympy symbols for a state of {x.numel()} entries")
    leaf = {x[i].element_hash(): symbols[i] for i in range(x.numel())}
    memo: dict[int, object] = {}

    unary = {
        ca.OP_NEG: lambda a: -a,
        ca.OP_EXP: sp.exp,
        ca.OP_LOG: sp.log,
        ca.OP_SQRT: sp.sqrt,
        ca.OP_SQ: lambda a: a**2,
        ca.OP_TWICE: lambda a: 2 * a,
        ca.OP_SIN: sp.sin,
        ca.OP_COS: sp.cos,
        ca.OP_TAN: sp.tan,
        ca.OP_ASIN: sp.asin,
        ca.OP_ACOS: sp.acos,
        ca.OP_ATAN: sp.atan,
        ca.OP_FABS: sp.Abs,
        ca.OP_INV: lambda a: 1 / a,
        ca.OP_SINH: sp.sinh,
        ca.OP_COSH: sp.cosh,
        ca.OP_TANH: sp.tanh,
        ca.OP_SIGN: sp.sign,
        ca.OP_NOT: lambda a: sp.Piecewise((1, sp.Eq(a, 0)), (0, True)),
    }
    binary = {
        ca.OP_ADD: lambda a, b: a + b,
        ca.OP_SUB: lambda a, b: a - b,
        ca.OP_MUL: lambda a, b: a * b,
        ca.OP_DIV: lambda a, b: a / b,
        ca.OP_POW: lambda a, b: a**b,
        ca.OP_CONSTPOW: lambda a, b: a**b,
        ca.OP_ATAN2: sp.atan2,
        ca.OP_LT: lambda a, b: sp.Piecewise((1, sp.StrictLessThan(a, b)), (0, True)),
        ca.OP_LE: lambda a, b: sp.Piecewise((1, sp.LessThan(a, b)), (0, True)),
        ca.OP_EQ: lambda a, b: sp.Piecewise((1, sp.Eq(a, b)), (0, True)),
        ca.OP_NE: lambda a, b: sp.Piecewise((1, sp.Ne(a, b)), (0, True)),
        ca.OP_IF_ELSE_ZERO: lambda c, y: sp.Piecewise((y, sp.Ne(c, 0)), (0, True)),
        ca.OP_FMIN: sp.Min,
        ca.OP_FMAX: sp.Max,
    }

    def conv(e: ca.SX):
        key = e.element_hash()
        if key in memo:
            return memo[key]
        if e.is_constant():
            v = float(ca.DM(e))
            out = sp.Integer(int(v)) if v.is_integer() else sp.Float(v, 17)
        elif e.is_symbolic():
            if key not in leaf:
                raise InvalidInputError(f"symbol {e.name()!r} is not an entry of the state")
            out = leaf[key]
        else:
            op = e.op()
            if op in unary and e.n_dep() == 1:
                out = unary[op](conv(e.dep(0)))
            elif op in binary:
                out = binary[op](conv(e.dep(0)), conv(e.dep(1)))
            else:
                raise InvalidInputError(f"sx_to_sympy: unsupported CasADi operation code {op}")
        memo[key] = out
        return out

    expr = ca.SX(expr)
    rows, cols = expr.shape
    def entry(i, j):
        e = expr[int(i), int(j)]
        return 0 if e.is_zero() else conv(e)

    return sp.Matrix(rows, cols, entry)


def sympy_lie_bracket(f, g, symbols: Sequence):
    r"""Eq. (A2) in SymPy: :math:`[f, g] = \partial g/\partial x\, f - \partial f/\partial x\, g`.

    Parameters
    ----------
    f, g : sympy.Matrix, shape (n, 1)
    symbols : sequence of sympy.Symbol, length n

    Returns
    -------
    sympy.Matrix, shape (n, 1)
    """
    import sympy as sp

    xs = sp.Matrix(list(symbols))
    return g.jacobian(xs) * f - f.jacobian(xs) * g
