"""Smoke tests: every example runs headless from the command line, and so does the demo."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from stratopt.plan import Plan

ROOT = Path(__file__).resolve().parents[1]


def run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT, timeout=timeout, check=False)


def test_reorient_egg_example(tmp_path, paper_hand):
    r = run("examples/reorient_egg.py", "--out", str(tmp_path), "--angle", "6")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "fitted-stratified" in r.stdout and "semi-stratified" in r.stdout
    for method in ("fitted-stratified", "semi-stratified"):
        plan = Plan.load(tmp_path / f"{method}.json")
        assert plan.method == method and plan.meta["checks"]["passed"]
        # recompute the last fingertips with Pinocchio: on the surface, at the reference contacts
        tips = paper_hand.fingertip_positions(plan.q[-1])
        egg = plan.surface_object()
        assert np.abs(egg.implicit_value(tips @ plan.object_rotation[-1])).max() < 1e-9
        assert len(list((tmp_path / method).glob("*.png"))) == 3


def test_verify_commutation_example(tmp_path):
    r = run("examples/verify_commutation.py", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "verify.json").read_text())
    by = {s["name"]: s for s in data["systems"]}
    assert by["fitted"]["switching_possible"] and not by["palm"]["switching_possible"]
    assert by["fitted"]["bottom_rank"] == 14
    assert "DISAGREES" in r.stdout  # two of the three brackets of Prop. 1's proof are not e_9


def test_demo_end_to_end(tmp_path):
    """The README's main job: plan, check, optimise, figures and the replay page."""
    out = tmp_path / "demo"
    r = subprocess.run([sys.executable, "-m", "stratopt", "demo", "--out", str(out)], capture_output=True, text=True,
                       cwd=ROOT, timeout=600, check=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for name in ("plan.json", "opt.json", "demo.html", "fig11_orientation_fitted.png", "fig12_joint_angles_finger1.png",
                 "fig08_contacts_3d.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 1000, name
    opt = Plan.load(out / "opt.json")
    assert opt.solver["start"] == "warm" and opt.solver["success"]
    assert "summary" in r.stdout and "total wall time" in r.stdout


def test_optimize_chosen_contacts_example(tmp_path):
    r = run("examples/optimize_chosen_contacts.py", "--out", str(tmp_path), "--angle", "6", "--max-segment", "3")
    assert r.returncode == 0, r.stdout + r.stderr
    plan, opt = Plan.load(tmp_path / "plan.json"), Plan.load(tmp_path / "optimized.json")
    assert plan.method == "fitted-stratified" and opt.method == "optimized"
    assert opt.solver["success"] and opt.meta["checks"]["passed"]
    chosen = opt.meta["optimize"]["chosen_contacts"]
    assert len(chosen) == 4  # 2 subsegments x 4 fingers, the final grasp kept
    moved = [np.abs(np.subtract(c["uv"], c["uv_plan"])).max() for c in chosen]
    assert max(moved) > 1e-3  # the optimiser did move the targets
    assert (tmp_path / "chosen_contacts.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_optimize_chosen_contacts_example_bad_input(tmp_path):
    out = tmp_path / "out"
    r = run("examples/optimize_chosen_contacts.py", "--out", str(out), "--angle", "6", "--knots", "0")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "knots" in r.stderr
    assert not out.exists()  # nothing written
