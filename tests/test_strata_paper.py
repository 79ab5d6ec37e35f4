"""The claims of [HLP] computed from the models: Proposition 1 (and its printed brackets),
Proposition 2, the bottom stratified fitted system (eq. 34), Theorem 1 and the
orientation chart of Sigma_f.

Every asserted value is computed; the paper's printed values appear only as the thing
compared against (PAPER_PROP1_CLAIM).  Entries are 1-based as in the paper.  Bracket
values at the initial grasp are exact small integers or 1/sqrt(2) multiples, compared
at 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest

from stratopt.errors import SwitchingNotPossibleError
from stratopt.lie import involutive_closure, is_nilpotent, rank_at
from stratopt.strata import fitted_system, palm_system
from stratopt.strata.analysis import (
    PAPER_PROP1_CLAIM,
    proposition1_brackets,
    stratum_ranks,
    theorem1,
    verify_system,
)

CHARTS = ("paper", "so3")


# ----------------------------------------------------------- Proposition 1
@pytest.mark.parametrize("chart", CHARTS)
def test_proposition1_brackets_of_the_proof(chart):
    S = palm_system(chart=chart)
    got = {b.label: b for b in proposition1_brackets(S)}
    # the fields the proof names: F_on = omega columns of S_1234, G_off = finger-1 fields of S_234
    assert [got[k].moving_on.name for k in ("[f2,g1]", "[f3,g2]", "[f1,g3]")] == ["w_o2", "w_o3", "w_o1"]
    assert [got[k].moving_off.name for k in ("[f2,g1]", "[f3,g2]", "[f1,g3]")] == ["dp_f1x", "dp_f1y", "dp_f1z"]
    # computed: unit vectors on different components of p_f1 (states 7..9)
    assert got["[f2,g1]"].entries == ((9, 1.0),)
    assert got["[f3,g2]"].entries == ((7, 1.0),)
    assert got["[f1,g3]"].entries == ((8, 1.0),)
    for b in got.values():
        assert not b.zero_test.is_zero and b.zero_test.method == "structural"


@pytest.mark.parametrize("chart", CHARTS)
def test_paper_claims_all_three_equal_e9_and_the_computation_disagrees(chart):
    # The equation after (27) prints [f2,g1] = [f3,g2] = [f1,g3] = e_9.  Only [f2,g1] is.
    assert set(PAPER_PROP1_CLAIM.values()) == {((9, 1.0),)}
    got = {b.label: b for b in proposition1_brackets(palm_system(chart=chart))}
    assert got["[f2,g1]"].agrees
    assert not got["[f3,g2]"].agrees and got["[f3,g2]"].entries != PAPER_PROP1_CLAIM["[f3,g2]"]
    assert not got["[f1,g3]"].agrees and got["[f1,g3]"].entries != PAPER_PROP1_CLAIM["[f1,g3]"]
    # the three are not even equal to one another
    assert len({b.entries for b in got.values()}) == 3


@pytest.mark.parametrize("chart", CHARTS)
def test_proposition1_brackets_for_every_free_finger(chart):
    # "these equations still hold if we define G_off as the last 3 vector fields of any
    # higher strata": with finger j free, [f_k, g_i] = (e_i x e_k) on p_fj.
    S = palm_system(chart=chart)
    for j in (1, 2, 3, 4):
        got = {b.label: b.entries for b in proposition1_brackets(S, free_finger=j)}
        base = 6 + 3 * (j - 1)
        assert got == {"[f2,g1]": ((base + 3, 1.0),), "[f3,g2]": ((base + 1, 1.0),), "[f1,g3]": ((base + 2, 1.0),)}


@pytest.mark.parametrize("chart", CHARTS)
def test_no_switching_in_sigma_f(chart):
    # Proposition 1: a non-commuting (moving-on, moving-off) pair in every higher stratum
    S = palm_system(chart=chart)
    bad = S.noncommuting_pairs()
    assert {p.stratum for p in bad} == {"S_234", "S_134", "S_124", "S_123"}
    assert not S.switching_possible()
    with pytest.raises(SwitchingNotPossibleError):
        S.check_switching()
    # the pairs of the proof are among them
    labels = {(p.stratum, p.moving_on.name, p.on_stratum, p.moving_off.name) for p in bad}
    assert ("S_234", "w_o2", "S_1234", "dp_f1x") in labels
    for p in bad:
        assert np.any(np.abs(p.bracket_at_x0) > 1e-12) or p.zero_test.method == "numeric"


def test_noncommuting_pair_counts_per_chart():
    # the paper chart has more non-commuting pairs: its w_o fields turn fingertips about
    # the palm origin, so they fail to commute with the translations of S_j1j2j3 too
    counts = {c: len(palm_system(chart=c).noncommuting_pairs()) for c in CHARTS}
    total = {c: len(palm_system(chart=c).pairs()) for c in CHARTS}
    assert total == {"paper": 224, "so3": 224}
    assert counts == {"paper": 96, "so3": 72}


# ----------------------------------------------------------- Proposition 2
def test_proposition2_every_bracket_of_sigma_fitted_is_zero():
    S = fitted_system()
    pairs = S.pairs()
    assert len(pairs) == 32  # 4 strata x 1 moving-off (z_i) x 8 moving-on
    assert all(p.commute and p.zero_test.method == "structural" for p in pairs)
    assert {p.moving_off.name for p in pairs} == {"z_1", "z_2", "z_3", "z_4"}
    assert S.switching_possible()
    S.check_switching()


@pytest.mark.parametrize("n", (3, 5))
def test_proposition2_holds_for_any_number_of_fingers(n):
    assert fitted_system(n).switching_possible()
    assert fitted_system(n, strata="all").switching_possible()


def test_bottom_stratified_fitted_system_spans_without_extension():
    S = fitted_system()
    b = S.bottom_stratified_system()
    x = b.reduce(S.initial_state)
    r = rank_at(list(b.system.fields), b.system.state, x)
    c = involutive_closure(list(b.system.fields), b.system.state, x)
    assert b.system.n == 14 and r.rank == 14 and c.rank == 14 and c.depth == 1
    assert is_nilpotent(list(b.system.fields), b.system.state, 1).nilpotent  # all brackets zero


# ----------------------------------------------------------- Theorem 1
def test_theorem1_on_the_paper_strata_does_not_span_along_one_chain():
    # With only S_1234 and the one-free-finger strata, a nested sequence is S_1234 < S_j1j2j3:
    # 6 object directions + (u, v, z) of one finger = 9 of 18.
    res = theorem1(fitted_system())
    assert (res.rank, res.n, res.holds) == (9, 18, False)
    assert res.chain[0] == "S_1234" and len(res.chain) == 2 and res.chains_checked == 4
    assert not res.ends_at_s0


def test_theorem1_holds_for_sigma_fitted_with_strata_down_to_s0():
    S = fitted_system(strata="all")
    res = theorem1(S)
    assert res.holds and res.rank == 18 and res.ends_at_s0
    assert res.chain == ("S_1234", "S_234", "S_34", "S_4", "S_0")
    assert res.chains_checked == 24  # 4! maximal chains in the lattice of 4 contacts
    # an explicit chain, and the paper-strata subset of the same system
    assert theorem1(S, chain=["S_1234", "S_0"]).holds
    assert theorem1(S, strata=["S_1234", "S_234", "S_134", "S_124", "S_123"]).rank == 9
    with pytest.raises(Exception, match="not nested"):
        theorem1(S, chain=["S_234", "S_134"])


@pytest.mark.parametrize("chart, paper_rank", [("paper", 15), ("so3", 9)])
def test_theorem1_for_sigma_f(chart, paper_rank):
    # Sigma_f is stratified controllable by Theorem 1 once S_0 is included (switching is
    # what fails, Corollary 1); on the paper's strata the best chain spans less.
    assert theorem1(palm_system(chart=chart)).rank == paper_rank
    assert theorem1(palm_system(chart=chart, strata="all")).holds


# ----------------------------------------------------------- orientation
def test_orientation_chart_changes_the_closure_of_s1234():
    paper = palm_system(chart="paper")
    so3 = palm_system(chart="so3")
    r_p, c_p = stratum_ranks(paper)
    r_s, c_s = stratum_ranks(so3)
    assert (r_p.rank, c_p.rank, c_p.depth) == (6, 12, 2)
    assert (r_s.rank, c_s.rank, c_s.depth) == (6, 6, 1)
    # the six directions the paper chart adds move fingertips but not the object:
    # [w, v] translate every fingertip, [w, w] turn them about the palm origin
    added = [v for t, v in zip(c_p.trees, c_p.values.T) if not isinstance(t, int)]
    assert len(added) == 6
    for v in added:
        assert np.allclose(v[:6], 0, atol=1e-12) and np.linalg.norm(v[6:]) > 0.5


def test_verify_report_matches_the_pieces():
    rep = verify_system("fitted")
    j = rep.to_json()
    assert (j["state_dim"], j["bottom_rank"], j["s1234_rank"], j["s1234_closure_rank"]) == (18, 14, 6, 6)
    assert j["switching_possible"] and j["stratified_controllable"]
    palm = verify_system("palm").to_json()
    assert (palm["s1234_rank"], palm["s1234_closure_rank"], palm["switching_possible"]) == (6, 12, False)
    assert [e["agrees_with_paper"] for e in palm["proposition1"]] == [True, False, False]
