"""``stratopt optimize``: exit codes, one-line errors, no partial output, progress on stderr."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from test_optimize import SMALL_TASK

from stratopt.cli import main
from stratopt.kinematics.hand import Hand
from stratopt.manipulation import ReorientationTask, plan_reorientation
from stratopt.plan import Plan


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    """A small plan that passes every check (see test_optimize)."""
    plan = plan_reorientation("fitted-stratified", SMALL_TASK, check=False)
    path = tmp_path_factory.mktemp("opt") / "plan.json"
    plan.save(path)
    return path


@pytest.fixture(scope="module")
def colliding_plan_file(tmp_path_factory):
    """The elbow-up grasp: its distal links graze the egg (docs/checks.md), so link_clearance fails."""
    plan = plan_reorientation("fitted-stratified", ReorientationTask(angle_deg=3.0, max_segment_deg=3.0),
                              hand=Hand.paper(link_radius=0.03), posture="elbow_up", check=False)
    path = tmp_path_factory.mktemp("opt") / "elbow_up.json"
    plan.save(path)
    return path


def test_success_prints_record_and_checks(plan_file, tmp_path, capsys):
    out = tmp_path / "opt.json"
    assert main(["optimize", str(plan_file), "--out", str(out), "--knots", "3"]) == 0
    stdout, stderr = capsys.readouterr()
    assert "iterations" in stdout and "Solve_Succeeded" in stdout and "contact_drift" in stdout
    assert "iter" in stderr and "objective" in stderr and "inf_pr" in stderr  # progress while IPOPT runs
    opt = Plan.load(out)
    assert opt.method == "optimized" and opt.solver["success"] and opt.solver["start"] == "warm"
    assert opt.meta["checks"]["passed"] is True


def test_cold_and_quiet(plan_file, tmp_path, capsys):
    out = tmp_path / "opt.json"
    assert main(["optimize", str(plan_file), "--out", str(out), "--knots", "3", "--cold", "--quiet"]) == 0
    _, stderr = capsys.readouterr()
    assert stderr == ""
    assert Plan.load(out).solver["start"] == "cold"


def test_failing_check_exits_1_and_writes_the_plan(colliding_plan_file, tmp_path, capsys):
    out = tmp_path / "opt.json"
    assert main(["optimize", str(colliding_plan_file), "--out", str(out), "--knots", "3", "--quiet"]) == 1
    stdout, _ = capsys.readouterr()
    assert "FAILED: link_clearance" in stdout
    assert out.exists()


def _one_line_error(capsys, argv, what):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse usage errors exit from inside parse_args
        rc = exc.code
    assert rc == 2
    stdout, stderr = capsys.readouterr()
    assert stdout == ""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and what in lines[0], stderr
    return lines[0]


def test_solver_failure_exits_2_naming_the_status_without_output(plan_file, tmp_path, capsys):
    out = tmp_path / "opt.json"
    line = _one_line_error(capsys, ["optimize", str(plan_file), "--out", str(out), "--knots", "3", "--quiet",
                                    "--max-iter", "2"], "Maximum_Iterations_Exceeded")
    assert line.startswith("stratopt optimize: error:")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_bad_input_is_one_line_exit_2(plan_file, tmp_path, capsys):
    out = tmp_path / "opt.json"
    _one_line_error(capsys, ["optimize", str(tmp_path / "missing.json"), "--out", str(out)], "does not exist")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    _one_line_error(capsys, ["optimize", str(bad), "--out", str(out)], "not valid JSON")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"schema": "stratopt.plan/1", "method": "x"}))
    _one_line_error(capsys, ["optimize", str(wrong), "--out", str(out)], "missing the keys")
    _one_line_error(capsys, ["optimize", str(plan_file), "--out", str(tmp_path / "nodir" / "o.json")],
                    "does not exist")
    _one_line_error(capsys, ["optimize", str(plan_file), "--out", str(out), "--knots", "0"], "--knots")
    _one_line_error(capsys, ["optimize", str(plan_file), "--out", str(out), "--z-min", "nan"], "--z-min")
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json", "wrong.json"]


def test_real_process_one_line_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "stratopt", "optimize", str(tmp_path / "none.json"), "--out",
                           str(tmp_path / "o.json")], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert proc.stdout == "" and len(proc.stderr.strip().splitlines()) == 1
    assert "does not exist" in proc.stderr
