"""Bad input everywhere in the CLI (issue 7, item 4): one line on stderr naming what is
wrong and what is allowed, exit code 2, no traceback, no partial output file."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def stratopt(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stratopt", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def assert_one_line_error(r: subprocess.CompletedProcess, *needles: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "malformed.json").write_text("{ this is not json")
    (d / "wrong_schema.json").write_text(json.dumps({"schema": "something/else", "q": []}))
    return d


@pytest.mark.parametrize("command", ["check", "view", "optimize"])
def test_missing_plan_file(command, files):
    extra = {"view": ["--html", str(files / "o.html")], "optimize": ["--out", str(files / "o.json")], "check": []}[command]
    r = stratopt(command, str(files / "nope.json"), *extra)
    assert_one_line_error(r, "does not exist")
    assert not (files / "o.html").exists() and not (files / "o.json").exists()


@pytest.mark.parametrize("command", ["check", "view", "optimize"])
def test_malformed_plan_file(command, files):
    extra = {"view": ["--html", str(files / "o.html")], "optimize": ["--out", str(files / "o.json")], "check": []}[command]
    line = assert_one_line_error(stratopt(command, str(files / "malformed.json"), *extra), "not valid JSON")
    assert "malformed.json" in line
    assert_one_line_error(stratopt(command, str(files / "wrong_schema.json"), *extra), "schema")
    assert not (files / "o.html").exists() and not (files / "o.json").exists()


def test_unknown_method(tmp_path):
    out = tmp_path / "p.json"
    line = assert_one_line_error(stratopt("plan", "--method", "rolling", "--out", str(out)), "--method")
    assert "fitted-stratified" in line and "semi-stratified" in line  # what is allowed
    assert not out.exists()


@pytest.mark.parametrize("axis", [("0", "0", "0"), ("nan", "1", "1"), ("inf", "0", "1")])
def test_zero_or_non_finite_axis(axis, tmp_path):
    out = tmp_path / "p.json"
    r = stratopt("plan", "--axis", *axis, "--out", str(out))
    assert_one_line_error(r, "axis")
    assert not out.exists()


@pytest.mark.parametrize("angle", ["nan", "inf", "abc"])
def test_bad_angle(angle, tmp_path):
    out = tmp_path / "p.json"
    assert_one_line_error(stratopt("plan", "--angle", angle, "--out", str(out)), "--angle")
    assert not out.exists()


def test_infeasible_target(tmp_path):
    """100 deg about [1, 1, 1]: refused with the reason (not a bad plan written)."""
    out = tmp_path / "p.json"
    r = stratopt("plan", "--angle", "100", "--max-segment", "5", "--out", str(out))
    line = assert_one_line_error(r, "infeasible")
    assert not out.exists()
    assert len(line) < 400


def test_unwritable_output(tmp_path):
    out = tmp_path / "no_such_dir" / "p.json"
    assert_one_line_error(stratopt("plan", "--angle", "4", "--out", str(out)), "does not exist")
    assert not out.exists()
    blocked = tmp_path / "ro"
    blocked.mkdir()
    blocked.chmod(0o500)
    try:
        r = stratopt("hand", "--urdf", str(blocked / "h.urdf"))
        if r.returncode == 2:  # as root the directory may still be writable; then nothing to test here
            assert_one_line_error(r, "not writable")
        else:
            assert (blocked / "h.urdf").exists()
    finally:
        blocked.chmod(0o700)
