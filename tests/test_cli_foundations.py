"""CLI: ``stratopt hand`` and the foundations demo, including bad input."""

from __future__ import annotations

import subprocess
import sys

import pinocchio as pin

from stratopt.cli import main


def run_cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stratopt", *args], capture_output=True, text=True, cwd=cwd)


def test_hand_writes_loadable_urdf(tmp_path):
    out = tmp_path / "hand.urdf"
    assert main(["hand", "--urdf", str(out)]) == 0
    model = pin.buildModelFromUrdf(str(out))
    assert model.nq == 12 and model.existFrame("finger4_tip")


def test_hand_unwritable_path_one_line_exit_2_no_file(tmp_path):
    target = tmp_path / "missing_dir" / "hand.urdf"
    r = run_cli("hand", "--urdf", str(target))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not exist" in lines[0] and "Traceback" not in r.stderr
    assert not target.exists()


def test_hand_directory_as_output(tmp_path):
    r = run_cli("hand", "--urdf", str(tmp_path))
    assert r.returncode == 2 and "is a directory" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_unknown_command_and_missing_flag():
    r = run_cli("frobnicate")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = run_cli("hand")
    assert r.returncode == 2 and "--urdf" in r.stderr
