"""Plan dataclass: schema validation and a lossless JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plan_factory import make_plan
from stratopt.errors import PlanFormatError
from stratopt.plan import SCHEMA, Plan


@pytest.fixture(scope="module")
def plan() -> Plan:
    return make_plan()


def test_round_trip_is_lossless(plan, tmp_path):
    path = plan.save(tmp_path / "p.json")
    again = Plan.load(path)
    for k in ("times", "q", "object_position", "object_rotation", "in_contact", "fitted", "fingertips_palm"):
        a, b = getattr(plan, k), getattr(again, k)
        assert a.dtype == b.dtype and np.array_equal(a, b), k  # bit-exact
    for k in ("method", "surface", "active_input", "stratum", "segments", "hand_urdf", "fingertip_frames", "task"):
        assert getattr(plan, k) == getattr(again, k), k
    assert json.loads(path.read_text())["schema"] == SCHEMA


def test_contact_intervals(plan):
    assert plan.contact_intervals(2) == [(0, plan.n_samples - 1)]
    iv = plan.contact_intervals(1)
    assert len(iv) == 2 and iv[0][0] == 0 and iv[1][1] == plan.n_samples - 1


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("q"), "missing the keys: q"),
        (lambda d: d.update(schema="other/9"), "unsupported plan schema"),
        (lambda d: d.update(times=d["times"][::-1]), "strictly increasing"),
        (lambda d: d.update(fitted=[[0.0]]), "fitted"),
        (lambda d: d.update(stratum=d["stratum"][:-1]), "stratum"),
        (lambda d: d.update(hand_urdf="nope"), "hand_urdf"),
    ],
)
def test_malformed_plans_raise(plan, mutate, message):
    d = plan.to_dict()
    mutate(d)
    with pytest.raises(PlanFormatError, match=message):
        Plan.from_dict(d)


def test_load_errors(tmp_path):
    with pytest.raises(PlanFormatError, match="does not exist"):
        Plan.load(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(PlanFormatError, match="not valid JSON"):
        Plan.load(bad)
    nan = tmp_path / "nan.json"
    d = make_plan(n_rot=2, n_reloc=3).to_dict()
    d["q"][0][0] = float("nan")
    nan.write_text(json.dumps(d))
    with pytest.raises(PlanFormatError, match="non-finite"):
        Plan.load(nan)
