"""CLI: ``stratopt hand`` and the foundations demo, including bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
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


def test_demo_writes_grasp(tmp_path, paper_hand):
    r = run_cli("demo", "--out", str(tmp_path / "d"))
    assert r.returncode == 0, r.stderr
    rec = json.loads((tmp_path / "d" / "grasp.json").read_text())
    q = np.array(rec["q"])
    tips = paper_hand.fingertip_positions(q)  # recomputed, not trusted from the file
    s = 1 / np.sqrt(2)
    np.testing.assert_allclose(tips, [[s, s, 0], [s, -s, 0], [-s, s, 0], [-s, -s, 0]], atol=1e-11)
    assert all(len(b) == 4 for b in rec["ik_branches"])
    assert "sigma_min" in r.stdout and os.path.getsize(tmp_path / "d" / "hand.urdf") > 1000
