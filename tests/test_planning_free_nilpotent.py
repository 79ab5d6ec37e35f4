"""The free nilpotent group of Steps 3-4 of Algorithm 4 [HLP]: tensor algebra, Hall
coordinates, the Chen-Fliess-Sussmann equation and the exact words.

Tolerances: every identity here is polynomial arithmetic on O(1) numbers, so a few
hundred ulps (<= 1e-12) is the honest bound; integration-based checks (solve_ivp,
rtol 1e-12) use 1e-9.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from stratopt.errors import InvalidInputError
from stratopt.lie.hall import witt_dimension
from stratopt.planning.free_nilpotent import FreeNilpotentAlgebra, invert_word, merge_word

CASES = [(2, 2), (2, 3), (2, 4), (3, 2), (3, 3)]
EXACT = 1e-12


@pytest.mark.parametrize("m,r", CASES)
def test_dimension_is_witt(m, r):
    alg = FreeNilpotentAlgebra(m, r)
    assert alg.z == sum(witt_dimension(m, k) for k in range(1, r + 1))


@pytest.mark.parametrize("m,r", CASES)
def test_exp_log_inverse_round_trip(m, r):
    alg = FreeNilpotentAlgebra(m, r)
    rng = np.random.default_rng(m * 10 + r)
    c = rng.normal(size=alg.z)
    x = alg.lie(c)
    g = alg.exp(x)
    assert alg.distance(alg.log(g), x) < EXACT
    np.testing.assert_allclose(alg.coordinates(alg.log(g)), c, atol=EXACT)
    assert alg.distance(alg.mul(g, alg.inverse(g)), alg.one()) < EXACT


@pytest.mark.parametrize("m,r", CASES)
def test_structure_constants_are_a_lie_algebra(m, r):
    """Integer constants, skew symmetry and the Jacobi identity (Definition 11)."""
    alg = FreeNilpotentAlgebra(m, r)
    C = alg.structure
    assert C.dtype.kind == "i"
    np.testing.assert_array_equal(C, -C.transpose(1, 0, 2))
    rng = np.random.default_rng(7)
    a, b, c = (rng.normal(size=alg.z) for _ in range(3))
    br = alg.bracket_coordinates
    jac = br(a, br(b, c)) + br(b, br(c, a)) + br(c, br(a, b))
    assert np.max(np.abs(jac)) < EXACT
    # the constants agree with the commutator computed in the tensor algebra
    lhs = alg.coordinates(alg.bracket(alg.lie(a), alg.lie(b)))
    np.testing.assert_allclose(lhs, br(a, b), atol=EXACT)


def test_commutator_word_sign_matches_a3():
    """Flows g1, g2, -g1, -g2 (A3, A10) give exp(eps^2 [X1, X2] + O(eps^3))."""
    alg = FreeNilpotentAlgebra(2, 2)
    eps = 0.3
    g = alg.word_element([(0, eps), (1, eps), (0, -eps), (1, -eps)])
    np.testing.assert_allclose(alg.coordinates(alg.log(g)), [0, 0, eps**2], atol=EXACT)


@pytest.mark.parametrize("m,r", CASES)
def test_forward_coordinates_round_trip(m, r):
    alg = FreeNilpotentAlgebra(m, r)
    rng = np.random.default_rng(3 + m + r)
    h = rng.normal(size=alg.z)
    np.testing.assert_allclose(alg.forward_coordinates(alg.second_kind(h)), h, atol=EXACT)


@pytest.mark.parametrize("m,r", CASES)
@pytest.mark.parametrize("seed", range(3))
def test_realise_is_exact_in_the_group(m, r, seed):
    """Step 4: the word's product equals the target in the group (not just to 2nd order)."""
    alg = FreeNilpotentAlgebra(m, r)
    rng = np.random.default_rng(100 * seed + m + r)
    target = alg.second_kind(rng.normal(size=alg.z))
    word = alg.realise(target)
    assert alg.distance(alg.word_element(word), target) < 1e-11
    # merged: no two consecutive flows of one generator, no zero times
    assert all(a[0] != b[0] for a, b in zip(word, word[1:]))
    assert all(t != 0.0 for _, t in word)


def test_bracket_word_of_degree_two_is_a10():
    alg = FreeNilpotentAlgebra(2, 2)
    w = alg.bracket_word(2, 0.25)
    assert w == [(0, 0.5), (1, 0.5), (0, -0.5), (1, -0.5)]
    w = alg.bracket_word(2, -0.25)
    assert w == [(0, -0.5), (1, 0.5), (0, 0.5), (1, -0.5)]


def test_realise_skips_an_ideal_exactly_modulo_it():
    """Skipping the degree-3 element [X2,[X1,X2]] (an ideal at step 3) leaves a residual
    that lies in its span only."""
    alg = FreeNilpotentAlgebra(2, 3)
    rng = np.random.default_rng(11)
    target = alg.second_kind(rng.normal(size=alg.z))
    word = alg.realise(target, skip=frozenset({4}))
    rest = alg.mul(alg.inverse(alg.word_element(word)), target)
    c = alg.coordinates(alg.log(rest))
    np.testing.assert_allclose(c[:4], 0.0, atol=EXACT)
    assert abs(c[4]) > 1e-3  # the skipped direction really was skipped


def test_merge_and_invert_words():
    assert merge_word([(0, 1.0), (0, -1.0), (1, 2.0), (1, 0.5), (0, 0.0), (1, 1.0)]) == [(1, 3.5)]
    assert invert_word([(0, 1.0), (1, 2.0)]) == [(1, -2.0), (0, -1.0)]


def _tensor_ode_solution(alg, v_of_t):
    """S(1) of (A6), dS/dt = S V(t), S(0) = 1, integrated in the tensor algebra."""
    sizes = [a.size for a in alg.one()]

    def unpack(y):
        out, k = [], 0
        for s in sizes:
            out.append(y[k:k + s])
            k += s
        return out

    def rhs(t, y):
        S = unpack(y)
        return np.concatenate(alg.mul(S, alg.lie(v_of_t(t))))

    sol = solve_ivp(rhs, (0, 1), np.concatenate(alg.one()), method="DOP853", rtol=1e-12, atol=1e-14)
    return unpack(sol.y[:, -1])


@pytest.mark.parametrize("m,r", [(2, 3), (3, 2), (2, 4)])
def test_cfs_equation_matches_the_formal_equation_a6(m, r):
    """Two ways to the forward Hall coordinates (A7) of a time-varying input:
    (a) integrate the CFS equation A(h) h' = v; (b) integrate dS/dt = S V (A6) in the
    tensor algebra and factor S(1) by peeling."""
    alg = FreeNilpotentAlgebra(m, r)
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, alg.z))

    def v(t):
        return a + b * np.sin(2 * t)

    sol = solve_ivp(lambda t, h: alg.cfs_rhs(h, v(t)), (0, 1), np.zeros(alg.z),
                    method="DOP853", rtol=1e-12, atol=1e-14)
    h_cfs = sol.y[:, -1]
    h_formal = alg.forward_coordinates(_tensor_ode_solution(alg, v))
    np.testing.assert_allclose(h_cfs, h_formal, atol=1e-9)


def test_cfs_degree_two_is_a9_and_degree_three_has_the_extra_term():
    """Forward CFS for m = 2, r = 3 (B1=g1, B2=g2, B3=[g1,g2], B4=[g1,B3], B5=[g2,B3]):
    h1' = v1, h2' = v2 (A8); h3' = v3 - h2 v1 and h4' = v4 - h3 v1 are (A9) as printed;
    h5' = v5 - h3 v2 + h2^2 v1 / 2 has a term (A9) omits."""
    alg = FreeNilpotentAlgebra(2, 3)
    assert [e.label for e in alg.basis] == ["g1", "g2", "[g1,g2]", "[g1,[g1,g2]]", "[g2,[g1,g2]]"]
    rng = np.random.default_rng(2)
    for _ in range(5):
        h, v = rng.normal(size=(2, 5))
        hd = alg.cfs_rhs(h, v)
        expected = [v[0], v[1], v[2] - h[1] * v[0], v[3] - h[2] * v[0],
                    v[4] - h[2] * v[1] + 0.5 * h[1] ** 2 * v[0]]
        np.testing.assert_allclose(hd, expected, atol=EXACT)
        a9_as_printed = v[4] - v[1] * h[2]
        assert abs(hd[4] - a9_as_printed) > 1e-6 or abs(h[1] ** 2 * v[0]) < 1e-6


def test_batch_rhs_matches_single():
    alg = FreeNilpotentAlgebra(3, 3)
    rng = np.random.default_rng(9)
    h, v = rng.normal(size=(2, 6, alg.z))
    batch = alg.cfs_rhs_batch(h, v)
    for i in range(6):
        np.testing.assert_allclose(batch[i], alg.cfs_rhs(h[i], v[i]), atol=EXACT)


def test_invalid_arguments():
    with pytest.raises(InvalidInputError, match="integer >= 1"):
        FreeNilpotentAlgebra(0, 2)
    with pytest.raises(InvalidInputError, match="step r"):
        FreeNilpotentAlgebra(2, 0)
    alg = FreeNilpotentAlgebra(2, 2)
    with pytest.raises(InvalidInputError, match="coordinates for a basis of size 3"):
        alg.lie([1.0, 2.0])
    with pytest.raises(InvalidInputError, match="generator index 5"):
        alg.exp_generator(5, 1.0)
    word_not_lie = alg.zero()
    word_not_lie[2][0] = 1.0  # X1 X1 alone is not a Lie element
    with pytest.raises(InvalidInputError, match="not a Lie element"):
        alg.coordinates(word_not_lie)
