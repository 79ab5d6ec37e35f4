"""``stratopt check PLAN``: exit codes 0 / 1 / 2, the table, --json, one-line errors, no partial output."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from test_checks import clear_plan, paper_plan

from stratopt.checks import CHECK_NAMES
from stratopt.cli import main


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    d = tmp_path_factory.mktemp("plans")
    return {"clear": clear_plan().save(d / "clear.json"), "paper": paper_plan().save(d / "paper.json"), "dir": d}


def run(capsys, *args):
    code = main(["check", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def test_all_pass_exit_0(capsys, plans):
    code, out, err = run(capsys, plans["clear"])
    assert code == 0 and err == ""
    lines = out.strip().splitlines()
    assert lines[-1].startswith("all 9 applicable checks pass")
    header = next(line for line in lines if line.startswith("check "))
    for col in ("worst", "at t [s]", "finger", "threshold", "result"):
        assert col in header
    for name in CHECK_NAMES:
        row = next(line for line in lines if line.startswith(name + " "))
        assert row.rstrip().endswith("PASS")


def test_failing_check_exit_1_named_on_last_line(capsys, plans):
    code, out, _ = run(capsys, plans["paper"])
    assert code == 1
    assert out.strip().splitlines()[-1] == "FAILED: link_clearance"
    row = next(line for line in out.splitlines() if line.startswith("link_clearance "))
    assert row.rstrip().endswith("FAIL") and " 2 " in row  # finger 2


def test_friction_flag(capsys, plans):
    code, out, _ = run(capsys, plans["clear"], "--friction", "0")
    assert code == 1 and out.strip().splitlines()[-1] == "FAILED: force_closure"
    code, out, _ = run(capsys, plans["clear"], "--friction", "0.3")
    assert code == 0


def test_sigma_min_and_only_flags(capsys, plans):
    code, out, _ = run(capsys, plans["clear"], "--sigma-min", "0.3", "--only", "sigma_min,joint_limits")
    assert code == 1 and out.strip().splitlines()[-1] == "FAILED: sigma_min"
    assert "N/A" in next(line for line in out.splitlines() if line.startswith("link_clearance "))


def test_finger_clearance_flag(capsys, plans):
    code, out, _ = run(capsys, plans["clear"], "--finger-clearance", "2", "--only", "finger_clearance")
    assert code == 1 and out.strip().splitlines()[-1] == "FAILED: finger_clearance"
    row = next(line for line in out.splitlines() if line.startswith("finger_clearance "))
    assert ">= 2" in row and row.rstrip().endswith("FAIL")
    assert "finger_clearance: finger1_link3_1 (finger 1) and finger3_link3_1 (finger 3) are apart by" in out


def test_json(capsys, plans):
    code, out, err = run(capsys, plans["paper"], "--json")
    assert code == 1
    rep = json.loads(out)  # stdout is exactly one JSON document
    assert rep["failed"] == ["link_clearance"] and [r["name"] for r in rep["results"]] == list(CHECK_NAMES)
    r = rep["results"][CHECK_NAMES.index("link_clearance")]
    assert r["status"] == "FAIL" and r["finger"] == 2 and isinstance(r["time"], float)
    one_line_error(err, "FAILED: link_clearance")
    code, out, err = run(capsys, plans["clear"], "--json")
    assert code == 0 and json.loads(out)["passed"] is True and err == ""


def test_figures_written_on_request(capsys, plans, tmp_path):
    code, out, _ = run(capsys, plans["clear"], "--figures", tmp_path)
    assert code == 0
    pngs = sorted(p.name for p in tmp_path.iterdir())
    assert len(pngs) == 3 and all(n.endswith(".png") for n in pngs)
    assert sum(line.startswith("wrote ") for line in out.splitlines()) == 3


@pytest.mark.parametrize("make, needles", [
    (lambda d: d / "missing.json", ("does not exist", "stratopt.plan/1")),
    (lambda d: d, ("is a directory", "stratopt.plan/1")),
    (lambda d: _write(d / "bad.json", "{not json"), ("not valid JSON", "stratopt.plan/1")),
    (lambda d: _write(d / "list.json", "[1, 2]"), ("a plan is a JSON object", "stratopt.plan/1")),
    (lambda d: _write(d / "schema.json", '{"schema": "other/2"}'), ("unsupported plan schema", "stratopt.plan/1")),
    (lambda d: _mutated(d / "q.json", q=[[0.0] * 12]), ("q", "shape")),
    (lambda d: _mutated(d / "qcols.json", q=[[0.0] * 9] * clear_plan().n_samples), ("nq = 12",)),
    (lambda d: _mutated(d / "surface.json", surface={"kind": "sphere", "params": {"radius": "big"}}), ("surface",)),
])
def test_bad_plan_files_exit_2_one_line(capsys, tmp_path, make, needles):
    path = make(tmp_path)
    out_dir = tmp_path / "figs"
    out_dir.mkdir()
    code, out, err = run(capsys, path, "--figures", out_dir)
    assert code == 2 and out == ""
    one_line_error(err, "stratopt check: error:", *needles)
    assert list(out_dir.iterdir()) == []  # no partial output


def _write(path, text):
    path.write_text(text)
    return path


def _mutated(path, **changes):
    d = clear_plan().to_dict()
    d.update(changes)
    path.write_text(json.dumps(d))
    return path


@pytest.mark.parametrize("args, needles", [
    (["--friction", "nan"], ("--friction", "finite number >= 0", "'nan'")),
    (["--friction", "-0.1"], ("--friction", ">= 0")),
    (["--friction", "abc"], ("--friction", "'abc'")),
    (["--sigma-min", "inf"], ("--sigma-min", "finite")),
    (["--finger-clearance", "nan"], ("--finger-clearance", "finite")),
    (["--drift-tol", "0"], ("--drift-tol", "> 0")),
    (["--only", "drift"], ("unknown check", "contact_drift")),
    (["--quadrants", "diag"], ("--quadrants", "auto")),
])
def test_bad_numbers_and_options_exit_2(capsys, plans, args, needles):
    with pytest.raises(SystemExit) as exc:
        main(["check", str(plans["clear"]), *args])
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    one_line_error(err, *needles)


def test_missing_figures_dir_exit_2(capsys, plans, tmp_path):
    code, out, err = run(capsys, plans["clear"], "--figures", tmp_path / "nope")
    assert code == 2 and out == ""
    one_line_error(err, "--figures", "does not exist")


def test_malformed_urdf_one_line_in_the_real_process(tmp_path):
    """urdfdom prints its XML errors from C++ onto fd 2: the check captures them, so the
    process still writes exactly one line (an in-process capsys would not see fd 2)."""
    path = _mutated(tmp_path / "urdf.json", hand_urdf="<robot name='x'><link name='a'/>")
    r = subprocess.run([sys.executable, "-m", "stratopt", "check", str(path)], check=False, capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    one_line_error(r.stderr, "hand_urdf", "URDF")


def test_console_entry_point(plans):
    """The real process: exit code, table on stdout, nothing on stderr."""
    r = subprocess.run([sys.executable, "-m", "stratopt", "check", str(plans["paper"])], check=False, capture_output=True, text=True)
    assert r.returncode == 1 and r.stdout.strip().splitlines()[-1] == "FAILED: link_clearance" and r.stderr == ""
