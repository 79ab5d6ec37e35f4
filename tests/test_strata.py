"""Stratified systems: the API contract, moving on/off classified from the constraints
(Defs. 8, 9 of [HLP]), the bottom stratified system (eq. 17) and the models' geometry.

Tolerances: constraint values and rotation identities are compared at 1e-12 (closed
forms in double precision); flows integrated with DOP853 at rtol 1e-12 are compared at
1e-8 (integration error ~1e-11 over unit times, well below it); a contact "broken" by
the paper chart's composite flow is asserted at > 1e-3 (the effect is O(t^2) = 1e-2).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from stratopt.errors import InvalidInputError, SwitchingNotPossibleError
from stratopt.strata import (
    BottomStratifiedSystem,
    Field,
    StratifiedSystem,
    Stratum,
    fitted_system,
    palm_system,
)
from stratopt.strata.models import (
    egg_implicit,
    egg_point,
    initial_contacts,
    left_jacobian_inverse,
    rotation_matrix,
    stratum_name,
)

X2 = ca.SX.sym("x", 2)


def parabola_system() -> StratifiedSystem:
    """phi = y - x^2: 'slide' is tangent to the curve, 'dx' touches it, 'dy' crosses it."""
    phi = X2[1] - X2[0] ** 2
    slide = Field("slide", ca.vertcat(1, 2 * X2[0]))
    return StratifiedSystem(
        X2,
        [phi],
        [
            Stratum("S_1", frozenset({0}), (slide,)),
            Stratum("S_0", frozenset(), (Field("dx", ca.vertcat(1, 0)), Field("dy", ca.vertcat(0, 1)), slide)),
        ],
        initial_state=[0.0, 0.0],
        name="parabola",
    )


# ------------------------------------------------------------------ contract
def test_contract_objects():
    f = Field("a", ca.vertcat(1, 0))
    s = Stratum("S_1", frozenset({0}), (f,))
    with pytest.raises(AttributeError):
        f.name = "b"  # frozen
    assert s.field("a") is f and s.field_names == ("a",) and s.codim == 1
    with pytest.raises(InvalidInputError, match="valid fields: a"):
        s.field("b")
    S = parabola_system()
    assert S.n == 2 and len(S.constraints) == 1 and S.state.shape == (2, 1)
    assert S.stratum("S_0").name == "S_0" and S.bottom_stratum.name == "S_1"
    with pytest.raises(InvalidInputError, match="valid strata: S_1, S_0"):
        S.stratum("S_9")
    assert S.state_names == ("x1", "x2") and S.constraint_names == ("phi_1",)


def test_field_paper_names_are_looked_up():
    S = palm_system()
    assert S.bottom_stratum.field("f2").name == "w_o2"
    assert S.stratum("S_234").field("g1").name == "dp_f1x"
    assert S.stratum("S_134").field("g3").name == "dp_f2z"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"constraints": [ca.vertcat(X2[0], X2[1])]}, "scalar"),
        ({"strata": []}, "at least one stratum"),
        ({"strata": [Stratum("S_1", frozenset({3}), ())]}, "valid indices"),
        ({"strata": [Stratum("S_1", frozenset(), ()), Stratum("S_1", frozenset(), ())]}, "duplicate stratum"),
        ({"strata": [Stratum("S", frozenset(), (Field("a", ca.vertcat(1, 0)), Field("a", ca.vertcat(0, 1))))]}, "duplicate field"),
        ({"strata": [Stratum("S", frozenset(), (Field("a", ca.vertcat(1, 0, 0)),))]}, "shape"),
        ({"strata": [Stratum("S", frozenset(), (Field("a", ca.vertcat(ca.SX.sym("q"), 0)),))]}, "not state"),
        ({"initial_state": [0.0]}, "entries"),
    ],
)
def test_construction_errors(kwargs, match):
    args = {"constraints": [X2[1]], "strata": [Stratum("S_1", frozenset({0}), ())]}
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        StratifiedSystem(X2, args["constraints"], args["strata"], initial_state=args.get("initial_state"))


def test_no_unique_bottom_stratum_is_an_error():
    S = StratifiedSystem(X2, [X2[0], X2[1]], [Stratum("S_1", frozenset({0}), ()), Stratum("S_2", frozenset({1}), ())])
    with pytest.raises(InvalidInputError, match="no unique bottom"):
        S.bottom_stratum


def test_x0_must_lie_in_the_lower_stratum():
    S = parabola_system()
    with pytest.raises(InvalidInputError, match="not in S_1"):
        S.classify("S_0", x0=[0.0, 1.0])
    with pytest.raises(InvalidInputError, match="substratum"):
        StratifiedSystem(X2, [X2[1]], [Stratum("S_1", frozenset({0}), ()), Stratum("S_0", frozenset(), ())]).classify(
            "S_1", "S_0", [0.0, 0.0]
        )


# ------------------------------------------------------------------ Defs 8, 9
def test_classification_is_computed_from_the_constraint():
    S = parabola_system()
    on, off = S.classify("S_0")
    assert [f.name for f in on] == ["slide"] and [f.name for f in off] == ["dx", "dy"]
    details = {c.field.name: c for c in S.classify_fields("S_0")}
    dx = details["dx"].tests[0]
    # dx is tangent to the parabola at x0 but leaves at second order (its curvature)
    assert (dx.keeps, dx.order, dx.value, dx.method) == (False, 2, pytest.approx(-2.0), "iterated")
    dy = details["dy"].tests[0]
    assert (dy.order, dy.value, dy.method) == (1, 1.0, "structural")
    assert details["slide"].moving_on and "moving on" in details["slide"].describe()


def test_fitted_classification_is_structural():
    S = fitted_system()
    for s in S.strata[1:]:
        on, off = S.classify(s)
        (free,) = set(range(4)) - s.active
        assert [f.name for f in off] == [f"z_{free + 1}"]
        assert {f.name for f in on} == {"v_o1", "v_o2", "v_o3", "w_o1", "w_o2", "w_o3", f"u_{free + 1}", f"v_{free + 1}"}
        for c in S.classify_fields(s):
            assert all(t.method == "structural" for t in c.tests)


def test_palm_classification_finds_the_symmetric_rotation():
    # In S_234 of Sigma_f the object moves without finger 1: every field breaks contact 1
    # except w_o3, the rotation about the egg's axis of revolution (z), which keeps it.
    for chart in ("paper", "so3"):
        S = palm_system(chart=chart)
        on_b, off_b = S.classify(S.bottom_stratum)
        assert len(on_b) == 6 and not off_b
        on, off = S.classify("S_234")
        assert [f.name for f in on] == ["w_o3"]
        assert {f.name for f in off} == {"v_o1", "v_o2", "v_o3", "w_o1", "w_o2", "dp_f1x", "dp_f1y", "dp_f1z"}
        for c in S.classify_fields("S_234"):
            assert c.breaks <= {0}


def test_classification_methods_by_chart():
    # so3: the object fields keep every contact identically (flows of a rigid motion);
    # paper chart: the w_o fields keep the contacts only along their own flow from x0.
    so3 = palm_system(chart="so3")
    paper = palm_system(chart="paper")
    m_so3 = {t.method for c in so3.classify_fields(so3.bottom_stratum) for t in c.tests}
    assert m_so3 <= {"structural", "identically"}
    w = [c for c in paper.classify_fields(paper.bottom_stratum) if c.field.name.startswith("w_o")]
    assert {t.method for c in w for t in c.tests} == {"iterated"}


# ------------------------------------------------------------------ eq. (17)
def test_bottom_stratified_fitted_system():
    S = fitted_system()
    b = S.bottom_stratified_system()
    assert isinstance(b, BottomStratifiedSystem)
    assert b.system.n == 14 and b.system.m == 14
    assert b.system.state_names == ("p_ox", "p_oy", "p_oz", "th_x", "th_y", "th_z",
                                    "u_1", "v_1", "u_2", "v_2", "u_3", "v_3", "u_4", "v_4")
    assert b.system.field_names[6:] == ("u_1", "v_1", "u_2", "v_2", "u_3", "v_3", "u_4", "v_4")
    assert b.field_strata == ("S_1234",) * 6 + ("S_234",) * 2 + ("S_134",) * 2 + ("S_124",) * 2 + ("S_123",) * 2
    assert np.array_equal(b.system.field_matrix(b.reduce(S.initial_state)), np.eye(14))
    assert [S.state_names[j] for j in b.cut_indices] == ["z_1", "z_2", "z_3", "z_4"]
    rng = np.random.default_rng(0)
    xr = rng.normal(size=14)
    full = b.embed(xr)
    assert np.array_equal(b.reduce(full), xr) and np.all(full[list(b.cut_indices)] == 0)
    assert np.array_equal(b.embed(xr, S.initial_state), full)
    for k in range(4):
        g = b.moving_off_field(k)
        assert g.name == f"z_{k + 1}"
        assert float(ca.DM(S.lie_derivative(g, k))) == 1.0
    with pytest.raises(InvalidInputError, match="entries"):
        b.embed(np.zeros(3))


def test_bottom_stratified_palm_system_keeps_the_whole_state():
    S = palm_system()
    b = S.bottom_stratified_system()
    assert b.system.n == 18 and b.cut_indices == ()
    assert b.system.field_names == ("v_o1", "v_o2", "v_o3", "w_o1", "w_o2", "w_o3",
                                    "w_o3@S_234", "w_o3@S_134", "w_o3@S_124", "w_o3@S_123")
    g = b.moving_off_field(0)
    assert g.name == "dp_f1x"  # largest outward L_g phi_1 at x0 (tie with dp_f1y broken by order)
    # every moving-on field of Sigma_f fails to commute with some moving-off field
    with pytest.raises(SwitchingNotPossibleError, match="commutes with every moving-off"):
        S.bottom_stratified_system(commuting_only=True)
    F = fitted_system()
    assert F.bottom_stratified_system(commuting_only=True).system.m == 14


def test_check_switching():
    fitted_system().check_switching()
    with pytest.raises(SwitchingNotPossibleError, match=r"in stratum S_234: moving-on \w+ \(S_1234\)"):
        palm_system().check_switching()


# ------------------------------------------------------------------ models
def test_models_for_any_number_of_fingers():
    for n in (1, 2, 3, 5):
        F = fitted_system(n)
        assert F.n == 6 + 3 * n and len(F.strata) == 1 + n and len(F.constraints) == n
        assert F.bottom_stratified_system().system.n == 6 + 2 * n
        P = palm_system(n)
        assert P.n == 6 + 3 * n
        assert np.allclose(P.constraint_values(P.initial_state), 0, atol=1e-12)
    assert len(fitted_system(3, strata="all").strata) == 8
    assert fitted_system(3, strata="all").stratum_names[-1] == "S_0"
    with pytest.raises(InvalidInputError, match="n_fingers"):
        fitted_system(0)
    with pytest.raises(InvalidInputError, match="chart"):
        palm_system(chart="euler")
    with pytest.raises(InvalidInputError, match="strata"):
        palm_system(strata="some")
    with pytest.raises(InvalidInputError, match="initial_contacts"):
        fitted_system(2, initial_contacts=[(0, 0)])


def test_state_numbering_and_initial_grasp():
    S = palm_system()
    assert S.state_names[6:9] == ("p_f1x", "p_f1y", "p_f1z")  # states 7..9 in the paper
    r = 1 / np.sqrt(2)
    tips = S.initial_state[6:].reshape(4, 3)
    assert np.allclose(tips, [[r, r, 0], [r, -r, 0], [-r, r, 0], [-r, -r, 0]], atol=1e-15)
    assert stratum_name((1, 2, 3), 4) == "S_234" and stratum_name((), 4) == "S_0"
    assert stratum_name((0, 9), 10) == "S_1,10"
    assert len(initial_contacts(3)) == 3


def test_egg_implicit_function():
    r = ca.SX.sym("r", 3)
    phi = ca.Function("phi", [r], [egg_implicit(r)])
    rng = np.random.default_rng(1)
    for u, v in rng.uniform([-1.0, -np.pi], [1.0, np.pi], size=(20, 2)):
        p = egg_point(u, v)
        assert abs(float(phi(p))) < 1e-12
        assert float(phi(0.9 * p)) < 0 < float(phi(1.1 * p))


def test_rotation_chart_matches_scipy_and_its_jacobian():
    th = ca.SX.sym("th", 3)
    R = ca.Function("R", [th], [rotation_matrix(th)])
    Jinv = ca.Function("J", [th], [left_jacobian_inverse(th)])
    rng = np.random.default_rng(2)
    for theta in [np.zeros(3), np.array([1e-4, -2e-4, 5e-5]), *rng.uniform(-1.5, 1.5, size=(5, 3))]:
        assert np.allclose(np.array(R(theta)), Rotation.from_rotvec(theta).as_matrix(), atol=1e-12)
        # theta_dot = J_l^{-1} omega must give R_dot R^T = [omega]x (spatial angular velocity)
        omega = rng.normal(size=3)
        thdot = np.array(Jinv(theta)).reshape(3, 3) @ omega
        h = 1e-6
        Rdot = (np.array(R(theta + h * thdot)) - np.array(R(theta - h * thdot))) / (2 * h)
        W = Rdot @ np.array(R(theta)).T
        assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], omega, atol=1e-7)


def _flow(S, field, x, t):
    F = ca.Function("f", [S.state], [field.expr])
    sol = solve_ivp(lambda _t, y: np.array(F(y)).ravel(), (0, t), x, method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


def test_so3_chart_keeps_contacts_along_object_flows_but_paper_chart_does_not():
    # translate, then rotate about x: a rigid motion keeps every glued fingertip on the
    # egg in the so3 chart; in the paper chart the fingertips turn about the palm origin
    # while the object turns about its own origin, and the contacts break.
    for chart, broken in (("so3", False), ("paper", True)):
        S = palm_system(chart=chart)
        b = S.bottom_stratum
        x = _flow(S, b.field("v_o2"), S.initial_state, 0.3)
        x = _flow(S, b.field("w_o1"), x, 0.5)
        x = _flow(S, b.field("w_o3"), x, 0.4)
        worst = np.max(np.abs(S.constraint_values(x)))
        if broken:
            assert worst > 1e-3, worst
        else:
            assert worst < 1e-8, worst
            # and the orientation coordinates are the rotation the fingertips underwent
            R = ca.Function("R", [S.state], [rotation_matrix(S.state[3:6])])(x)
            p_rel0 = S.initial_state[6:9] - S.initial_state[0:3]
            assert np.allclose(np.array(R) @ p_rel0, x[6:9] - x[0:3], atol=1e-8)
