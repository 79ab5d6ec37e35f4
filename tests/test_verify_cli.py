"""``stratopt verify``: the table, the summary lines, the documented JSON and the time.

The time limit is asserted on the computation in-process (< 2 s, measured ~0.6 s on
the 2-core reference machine); interpreter start-up and the imports of the whole
package come on top (~1 s there, see docs/lie_and_strata.md).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import pytest

from stratopt.cli import main
from stratopt.strata.analysis import verify

REQUIRED = {
    "name": str,
    "state_dim": int,
    "bottom_rank": int,
    "s1234_rank": int,
    "s1234_closure_rank": int,
    "switching_possible": bool,
    "stratified_controllable": bool,
    "pairs": list,
}
PAIR = {"stratum": str, "moving_on": str, "moving_off": str, "commute": bool, "bracket": list}


@pytest.fixture(scope="module")
def json_all():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["verify", "--json"])
    assert rc == 0
    return json.loads(buf.getvalue())


def test_json_schema(json_all):
    assert set(json_all) == {"systems"}
    names = [s["name"] for s in json_all["systems"]]
    assert names == ["palm", "palm_so3", "fitted"]
    for s in json_all["systems"]:
        for key, typ in REQUIRED.items():
            assert isinstance(s[key], typ), (s["name"], key)
        assert s["pairs"]
        for p in s["pairs"]:
            for key, typ in PAIR.items():
                assert isinstance(p[key], typ), key
            assert len(p["bracket"]) == s["state_dim"]
            assert all(isinstance(v, float) for v in p["bracket"])


def test_json_values(json_all):
    by = {s["name"]: s for s in json_all["systems"]}
    assert by["fitted"]["switching_possible"] and by["fitted"]["bottom_rank"] == 14
    assert by["fitted"]["stratified_controllable"]
    assert all(p["commute"] for p in by["fitted"]["pairs"])
    for name, closure in (("palm", 12), ("palm_so3", 6)):
        s = by[name]
        assert not s["switching_possible"] and s["state_dim"] == 18
        assert (s["s1234_rank"], s["s1234_closure_rank"]) == (6, closure)
        prop = {e["bracket"]: e for e in s["proposition1"]}
        assert prop["[f2,g1]"]["entries"] == [[9, 1.0]] and prop["[f3,g2]"]["entries"] == [[7, 1.0]]
        assert prop["[f1,g3]"]["entries"] == [[8, 1.0]] and not prop["[f1,g3]"]["agrees_with_paper"]
    # the [f2,g1] pair of the proof, at the initial grasp
    pair = next(
        p for p in by["palm"]["pairs"]
        if (p["stratum"], p["moving_on"], p["moving_on_stratum"], p["moving_off"]) == ("S_234", "w_o2", "S_1234", "dp_f1x")
    )
    assert not pair["commute"] and pair["bracket"] == [0.0] * 8 + [1.0] + [0.0] * 9


def test_table_and_summary(capsys):
    assert main(["verify", "--system", "fitted"]) == 0
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if line.startswith("system"))
    for col in ("stratum", "moving-on field", "moving-off field", "bracket", "commute"):
        assert col in header
    assert re.search(r"^fitted\s+S_234\s+v_o1 \(S_1234\)\s+z_1\s+0\s+yes\s+structural$", out, re.M)
    assert "switching possible (Corollary 1): yes, all 32" in out
    assert "14 fields on 14 states (cut: z_1, z_2, z_3, z_4), rank 14" in out
    assert "stratified controllable (Theorem 1): yes" in out
    assert "S_1234 \u2282 S_234 \u2282 S_34 \u2282 S_4 \u2282 S_0, rank 18 of 18: holds" in out


def test_table_for_sigma_f_reports_the_disagreement(capsys):
    assert main(["verify", "--system", "palm"]) == 0
    out = capsys.readouterr().out
    assert "[f2,g1] = [w_o2,dp_f1x] = 1*e9   paper: 1*e9   agrees" in out
    assert "[f3,g2] = [w_o3,dp_f1y] = 1*e7   paper: 1*e9   DISAGREES" in out
    assert "[f1,g3] = [w_o1,dp_f1z] = 1*e8   paper: 1*e9   DISAGREES" in out
    assert "switching possible (Corollary 1): no, 96 of 224" in out
    assert "involutive closure rank 12 (bracket depth 2" in out
    rows = [line for line in out.splitlines() if line.startswith("palm ")]
    assert len(rows) == 224 and sum(line.split()[-2] == "no" for line in rows) == 96


def test_bad_system_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["verify", "--system", "euler"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_full_verification_is_fast():
    verify()  # warm CasADi's first-call costs as a real run would pay them once
    t = time.perf_counter()
    verify()
    assert time.perf_counter() - t < 2.0


def test_console_entry_point_runs():
    res = subprocess.run([sys.executable, "-m", "stratopt", "verify", "--system", "fitted", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["systems"][0]["name"] == "fitted"
