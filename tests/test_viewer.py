"""The meshcat review scene, its animation, the HTML export, the loopback server and
``stratopt view`` on bad input.  (The page in a real browser: test_viewer_browser.py.)"""

from __future__ import annotations

import asyncio
import json
import math
import os
import re
import subprocess
import sys
import time
import urllib.request
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from hand_models import Sphere, allegro_package_dir, allegro_urdf_path
from stratopt.cli import main
from stratopt.errors import InvalidInputError, PlanFormatError
from stratopt.kinematics.fitted_map import object2palm
from stratopt.kinematics.hand import Hand
from stratopt.manipulation.allegro import plan_allegro_reorientation
from stratopt.plan import Plan
from stratopt.viz import meshcat_scene as ms
from stratopt.viz.contacts import contact_points
from stratopt.viz.html import remote_urls, viewer_bundle
from tests.plan_factory import make_plan


@pytest.fixture(scope="module")
def plan() -> Plan:
    return make_plan()


def allegro_plan(T: int = 5, package_dirs=None) -> Plan:
    """A small Allegro plan (no planner): fingers flex and back, finger 1 lifts in between."""
    hand = Hand.allegro()
    q0 = hand.neutral()
    qs = np.array([q0 + 0.15 * math.sin(math.pi * k / (T - 1)) for k in range(T)])
    tips = np.array([hand.fingertip_positions(q) for q in qs])
    F = hand.n_fingers
    contact = np.ones((T, F), bool)
    contact[1:-1, 0] = False
    return Plan(method="test-allegro", times=np.linspace(0.0, 1.0, T), q=qs,
                object_position=np.tile(tips[0].mean(axis=0), (T, 1)), object_rotation=np.tile(np.eye(3), (T, 1, 1)),
                surface=Sphere(0.03).to_dict(), in_contact=contact, fitted=np.zeros((T, F, 3)),
                fingertips_palm=tips, active_input=[""] * T, stratum=["S"] * T, segments=[],
                hand_urdf=allegro_urdf_path().read_text(), fingertip_frames=list(hand.fingertip_frames),
                hand_name="allegro_right",
                package_dirs=[str(allegro_package_dir())] if package_dirs is None else package_dirs)


def recorded(plan: Plan, **show) -> tuple[ms.PlanScene, ms.RecordingWindow]:
    scene = ms.PlanScene(plan)
    vis = ms.recording_visualizer()
    scene.show(vis, **show)
    return scene, vis.window


def decoded(window: ms.RecordingWindow) -> list[dict]:
    return [umsgpack.unpackb(c) for c in window.commands()]


def node(window: ms.RecordingWindow, path: str):
    n = window.tree
    for part in ("meshcat/" + path).split("/"):
        assert part in n, f"no node {part!r} on the way to {path!r}; children: {sorted(n)}"
        n = n[part]
    return n


def animation_clips(window: ms.RecordingWindow) -> dict[str, dict]:
    anims = [c for c in decoded(window) if c["type"] == "set_animation"]
    assert len(anims) == 1
    return {a["path"]: a["clip"] for a in anims[0]["animations"]}


def track(clip: dict, name: str) -> tuple[np.ndarray, list]:
    (tr,) = [t for t in clip["tracks"] if t["name"] == "." + name]
    return np.array([k["time"] for k in tr["keys"]]), [k["value"] for k in tr["keys"]]


# --------------------------------------------------------------------- scene


def test_scene_has_hand_object_contacts_traces_palm_frame(plan):
    scene, w = recorded(plan)
    gnames = [g.name for g in scene.visual_model.geometryObjects]
    assert len(gnames) == 28  # 4 palm mounts + 4 fingers x (3 joint spheres, 2 links, 1 tip)
    for name in gnames:
        assert node(w, f"plan/hand/visuals/{name}").object is not None, name
    objects = {c["path"]: c for c in decoded(w) if c["type"] == "set_object"}
    egg = objects["/meshcat/plan/object"]["object"]
    (material,) = egg["materials"]
    assert material["type"] == "MeshLambertMaterial" and material["transparent"] is True
    assert material["opacity"] == pytest.approx(ms.OBJECT_OPACITY)
    mesh = plan.surface_object().mesh(32, 48)
    (geometry,) = egg["geometries"]
    n_floats = len(geometry["data"]["attributes"]["position"]["array"].data) // 4  # float32
    assert n_floats == mesh.vertices.size
    assert "/meshcat/plan/palm_frame" in objects and "/meshcat/plan/object/frame" in objects
    for i in range(1, 5):
        for state, color in (("in_contact", ms.COLOR_IN_CONTACT), ("relocating", ms.COLOR_RELOCATING)):
            sphere = objects[f"/meshcat/plan/contacts/finger{i}/{state}"]["object"]
            assert sphere["materials"][0]["color"] == color and sphere["geometries"][0]["type"] == "SphereGeometry"
        trace = objects[f"/meshcat/plan/traces/finger{i}"]["object"]
        assert trace["object"]["type"] == "Line"
        n_points = len(trace["geometries"][0]["data"]["attributes"]["position"]["array"].data) // 12
        assert n_points == plan.n_samples  # below the trace cap: every sample


def test_static_pose_is_pinocchio_placement_and_contact_state(plan):
    k = 31  # finger 1 has just left the object (first relocation sample)
    assert not plan.in_contact[k, 0] and plan.in_contact[k, 1:].all()
    scene, w = recorded(plan, sample=k)
    model = pin.buildModelFromXML(plan.hand_urdf)
    gmodel = pin.buildGeomFromUrdfString(model, plan.hand_urdf, pin.GeometryType.VISUAL)
    data, gdata = model.createData(), pin.GeometryData(gmodel)
    pin.forwardKinematics(model, data, plan.q[k])
    pin.updateGeometryPlacements(model, data, gmodel, gdata)
    for g, obj in enumerate(gmodel.geometryObjects):
        blob = node(w, f"plan/hand/visuals/{obj.name}").transform
        M = np.array(umsgpack.unpackb(blob)["matrix"]).reshape(4, 4).T  # column-major
        np.testing.assert_allclose(M[:3, 3], gdata.oMg[g].translation, atol=1e-6)  # float32 on the wire
        np.testing.assert_allclose(M[:3, :3], gdata.oMg[g].rotation, atol=1e-6)
    for i in range(1, 5):
        tip = gdata.oMg[gmodel.getGeometryId(f"finger{i}_tip_0")].translation
        marker = np.array(umsgpack.unpackb(node(w, f"plan/contacts/finger{i}").transform)["matrix"]).reshape(4, 4).T
        np.testing.assert_allclose(marker[:3, 3], tip, atol=1e-6)  # the marker sits on the drawn fingertip
        for state in ("in_contact", "relocating"):
            props = [umsgpack.unpackb(p) for p in node(w, f"plan/contacts/finger{i}/{state}").properties]
            (visible,) = [p["value"] for p in props if p["property"] == "visible"]
            assert visible == (bool(plan.in_contact[k, i - 1]) == (state == "in_contact"))


def test_animation_tracks_match_plan_and_switch_at_contact_changes(plan):
    scene, w = recorded(plan)
    clips = animation_clips(w)
    T_play = scene.playback_seconds
    assert T_play == ms.MIN_PLAYBACK_SECONDS  # the 1.17 s plan is stretched to the minimum
    # every clip spans the same [0, T_play]: looping stays in step
    for path, clip in clips.items():
        assert clip["fps"] == 1
        for tr in clip["tracks"]:
            times = [k["time"] for k in tr["keys"]]
            assert times[0] == 0.0 and times[-1] == pytest.approx(T_play, rel=1e-6), (path, tr["name"])
    # palm mounts do not move: no clip; every finger geometry has one
    moving = {p.rsplit("/", 1)[1] for p in clips if "/hand/visuals/" in p}
    assert moving == {g.name for g in scene.visual_model.geometryObjects if not g.name.startswith("palm")}
    # finger 1's link at keyframe kk equals Pinocchio's placement at that sample
    model = pin.buildModelFromXML(plan.hand_urdf)
    gmodel = pin.buildGeomFromUrdfString(model, plan.hand_urdf, pin.GeometryType.VISUAL)
    data, gdata = model.createData(), pin.GeometryData(gmodel)
    gid = gmodel.getGeometryId("finger1_link3_1")
    times, pos = track(clips["/meshcat/plan/hand/visuals/finger1_link3_1"], "position")
    _, quat = track(clips["/meshcat/plan/hand/visuals/finger1_link3_1"], "quaternion")
    for kk in (0, 45, len(scene.frames) - 1):
        k = scene.frames[kk]
        pin.forwardKinematics(model, data, plan.q[k])
        pin.updateGeometryPlacements(model, data, gmodel, gdata)
        assert times[kk] == pytest.approx(scene.playback_times[k], abs=1e-5)
        np.testing.assert_allclose(pos[kk], gdata.oMg[gid].translation, atol=1e-6)
        q_ref = pin.Quaternion(gdata.oMg[gid].rotation).coeffs()  # x, y, z, w like three.js
        assert abs(abs(np.dot(quat[kk], q_ref)) - 1) < 1e-6
    # the contact marker follows plan.fingertips_palm
    _, tips = track(clips["/meshcat/plan/contacts/finger1"], "position")
    np.testing.assert_allclose(tips, plan.fingertips_palm[scene.frames, 0], atol=1e-6)
    # finger 1 leaves the object at sample 31 and is back at the last sample: exact switch times
    times, vis_on = track(clips["/meshcat/plan/contacts/finger1/in_contact"], "visible")
    np.testing.assert_allclose(times, scene.playback_times[[0, 31, plan.n_samples - 1]], atol=1e-5)
    assert vis_on == [True, False, True]
    _, vis_reloc = track(clips["/meshcat/plan/contacts/finger1/relocating"], "visible")
    assert vis_reloc == [False, True, False]
    # the object turns, so it is animated
    assert "/meshcat/plan/object" in clips


def test_animation_command_is_last_and_options(plan):
    _, w = recorded(plan, autoplay=False, loop=False)
    cmds = decoded(w)
    assert cmds[-1]["type"] == "set_animation" and all(c["type"] != "set_animation" for c in cmds[:-1])
    assert cmds[-1]["options"] == {"play": False, "repetitions": 1}
    _, w = recorded(plan)
    assert decoded(w)[-1]["options"] == {"play": True, "repetitions": math.inf}


def test_keyframe_subsampling_keeps_changes_and_the_cap(plan):
    assert np.array_equal(ms.keyframe_indices(plan, 500), np.arange(plan.n_samples))
    for cap in (10, 40, 117):
        k = ms.keyframe_indices(plan, cap)
        assert len(k) == cap and np.all(np.diff(k) > 0) and k[0] == 0 and k[-1] == plan.n_samples - 1
    # 8 change samples + first and last: a cap of 2 thins them
    k = ms.keyframe_indices(plan, 2)
    assert len(k) <= 2 and k[0] == 0 and k[-1] == plan.n_samples - 1
    k = ms.keyframe_indices(plan, 20)
    # finger 1 leaves at 31 and lands at 117; the active input switches z_1 -> v_1 -> z_1 at 60 and 89
    for s in (30, 31, 59, 60, 88, 89, 116, 117):
        assert s in k
    for bad in (1, 0, -3, 2.5, True, "10"):
        with pytest.raises(InvalidInputError, match="max_frames must be an integer >= 2"):
            ms.keyframe_indices(plan, bad)


def test_playback_mapping_and_options(plan):
    scene = ms.PlanScene(plan, playback_seconds=2.5, max_frames=30)
    assert scene.playback_times[0] == 0 and scene.playback_times[-1] == pytest.approx(2.5)
    assert len(scene.frames) <= 30
    for bad in (0, -1.0, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match="playback_seconds must be a finite number > 0"):
            ms.PlanScene(plan, playback_seconds=bad)
    with pytest.raises(InvalidInputError, match=r"sample index must be an integer in \[0, 118\)"):
        ms.scene_html(plan, sample=118)
    one = plan.with_(**{f: getattr(plan, f)[:1] for f in ("times", "q", "object_position", "object_rotation",
                                                          "in_contact", "fitted", "fingertips_palm")},
                     active_input=plan.active_input[:1], stratum=plan.stratum[:1])
    _, w = recorded(one)
    assert all(c["type"] != "set_animation" for c in decoded(w))  # one sample: nothing to animate


# ------------------------------------------------------------------- allegro


def test_allegro_meshes_are_embedded():
    p = allegro_plan()
    scene, w = recorded(p)
    objs = [c for c in decoded(w) if c["type"] == "set_object" and "/hand/visuals/" in c["path"]]
    assert len(objs) == scene.visual_model.ngeoms == 21
    stl = [o for o in objs if o["object"]["geometries"][0].get("format") == "stl"]
    assert len(stl) == 21 and all(len(o["object"]["geometries"][0]["data"].data) > 1000 for o in stl)


@pytest.fixture(scope="module")
def allegro_reorientation() -> Plan:
    """A planned Allegro plan with fingertip spheres: 10 deg, fingers relocating."""
    return plan_allegro_reorientation(angle_deg=10.0)


def drawn_marker_positions(scene: ms.PlanScene, w: ms.RecordingWindow) -> tuple[np.ndarray, ...]:
    """What the page draws: (F, 3) static marker positions (the pose shown), the (K, F, 3)
    animation track, the (T, F, 3) traces (below the trace cap: every sample)."""
    F = scene.plan.n_fingers
    static = np.array([np.array(umsgpack.unpackb(node(w, f"plan/contacts/finger{i}").transform)["matrix"])
                       .reshape(4, 4).T[:3, 3] for i in range(1, F + 1)])
    clips = animation_clips(w)
    anim = np.stack([np.array(track(clips[f"/meshcat/plan/contacts/finger{i}"], "position")[1])
                     for i in range(1, F + 1)], axis=1)
    objects = {c["path"]: c for c in decoded(w) if c["type"] == "set_object"}
    traces = []
    for i in range(1, F + 1):
        arr = objects[f"/meshcat/plan/traces/finger{i}"]["object"]["geometries"][0]["data"]["attributes"]["position"]
        traces.append(np.frombuffer(arr["array"].data, dtype=np.float32).reshape(-1, 3))
    return static, anim, np.stack(traces, axis=1)


def test_markers_sit_on_the_object_for_fingertip_spheres(allegro_reorientation):
    """Fingertip spheres: the fingertip frame is the sphere's centre, rho off the object; the
    markers and traces are at the sphere's point nearest the object, on the surface in contact."""
    p = allegro_reorientation
    rho = p.tip_radius
    assert rho > 0 and p.in_contact.any() and not p.in_contact.all()
    k = int(np.nonzero(~p.in_contact[:, 0])[0][0])  # finger 1's first relocation sample
    scene, w = recorded(p, sample=k)
    x = scene.marker_positions
    assert x.shape == p.fingertips_palm.shape
    np.testing.assert_array_equal(x, contact_points(p))
    r = p.surface_object().radius
    dist = np.linalg.norm(x - p.object_position[:, None, :], axis=-1)
    assert np.abs(dist - r)[p.in_contact].max() < 1e-9  # on the sphere whenever in contact
    assert np.abs(np.linalg.norm(x - p.fingertips_palm, axis=-1) - rho).max() < 1e-9  # rho from the frame
    for k2 in (0, k):  # eq. (29) on the physical surface, sample by sample
        ref = object2palm(p.surface_object(), p.object_rotation[k2], p.object_position[k2], p.fitted[k2])
        np.testing.assert_allclose(x[k2], ref, rtol=0, atol=1e-15)
    static, anim, traces = drawn_marker_positions(scene, w)
    assert len(traces) == p.n_samples
    np.testing.assert_allclose(static, x[k], rtol=0, atol=1e-6)  # float32 on the wire
    np.testing.assert_allclose(anim, x[scene.frames], rtol=0, atol=1e-6)
    np.testing.assert_allclose(traces, x, rtol=0, atol=1e-6)


def test_markers_are_the_fingertip_frames_for_point_fingertips(plan):
    """Point fingertips (the paper's hand): the markers are at fingertips_palm, which is also
    what eq. (29) of plan.fitted on the surface gives."""
    assert plan.tip_radius == 0
    scene, w = recorded(plan)
    np.testing.assert_allclose(scene.marker_positions, plan.fingertips_palm, rtol=0, atol=1e-9)
    surface = plan.surface_object()
    eq29 = np.array([object2palm(surface, plan.object_rotation[k], plan.object_position[k], plan.fitted[k])
                     for k in range(plan.n_samples)])
    np.testing.assert_allclose(eq29, plan.fingertips_palm, rtol=0, atol=1e-9)
    _, anim, traces = drawn_marker_positions(scene, w)
    np.testing.assert_allclose(anim, plan.fingertips_palm[scene.frames], rtol=0, atol=1e-6)
    np.testing.assert_allclose(traces, plan.fingertips_palm, rtol=0, atol=1e-6)


def test_allegro_package_dir_inside_the_package_is_completed():
    # URIs are package://example-robot-data/robots/...: '.../robots' alone would not resolve them
    assert allegro_package_dir().name == "share"  # what Pinocchio needs
    robots = allegro_package_dir() / "example-robot-data" / "robots"
    assert robots.is_dir()
    dirs = ms._package_dirs(allegro_plan(package_dirs=[str(robots)]))
    assert str(robots.parents[1]) in dirs
    ms.PlanScene(allegro_plan(package_dirs=[]))  # falls back on the installed example-robot-data


def test_missing_meshes_name_the_package_dirs(tmp_path):
    p = allegro_plan(package_dirs=[str(tmp_path)]).with_(hand_name="someone_else")
    with pytest.raises(PlanFormatError, match="package dirs searched: .*package_dirs' must list"):
        ms.PlanScene(p)


def test_bad_urdf_and_wrong_nq(plan):
    with pytest.raises(PlanFormatError, match="'hand_urdf' is not a URDF Pinocchio can load"):
        ms.PlanScene(plan.with_(hand_urdf="<robot name='x'><link name='a'/><joint/></robot>"))
    small = allegro_plan()
    with pytest.raises(PlanFormatError, match="'q' has 16 columns but the hand in 'hand_urdf' has nq = 12"):
        ms.PlanScene(small.with_(hand_urdf=plan.hand_urdf, fingertip_frames=plan.fingertip_frames))


# --------------------------------------------------------------------- export


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        self.refs += [(tag, k, v) for k, v in attrs if k in ("src", "href", "srcset", "data")]


def test_export_is_self_contained(plan, tmp_path):
    res = ms.export_html(plan, tmp_path / "p.html")
    page = res.path.read_text()
    assert res.n_bytes == len(page.encode()) and res.n_keyframes == plan.n_samples
    assert viewer_bundle() in page  # the viewer is inline
    assert remote_urls(page) == []
    refs = _Refs()
    refs.feed(page)
    assert refs.refs == []  # no <script src>, <link href>, <img src>: nothing to load
    assert "fetch(" not in page.split(viewer_bundle())[1]  # our own script decodes in place
    # measured: 1.30 MB for this plan (0.85 MB of it is meshcat's viewer); keep an eye on growth
    assert 0.9e6 < res.n_bytes < 2.0e6
    assert list(tmp_path.iterdir()) == [res.path]


def test_export_failure_leaves_no_file_and_keeps_an_old_one(plan, tmp_path):
    out = tmp_path / "p.html"
    out.write_text("old")
    with pytest.raises(PlanFormatError):
        ms.export_html(plan.with_(hand_urdf="<robot name='x'><joint/></robot>"), out)
    assert out.read_text() == "old" and list(tmp_path.iterdir()) == [out]
    with pytest.raises(InvalidInputError, match="does not exist"):
        ms.export_html(plan, tmp_path / "no" / "p.html")
    with pytest.raises(InvalidInputError, match="is a directory"):
        ms.export_html(plan, tmp_path)
    assert list(tmp_path.iterdir()) == [out]


def test_remote_url_check():
    assert remote_urls('<svg xmlns="http://www.w3.org/2000/svg"></svg>') == []
    assert remote_urls('<script src="https://cdn.example.com/x.js"></script>') == ["https://cdn.example.com/x.js"]
    assert remote_urls(viewer_bundle()) == []


def test_recording_window_rules():
    w = ms.RecordingWindow()
    vis = ms.recording_visualizer()
    w = vis.window
    import meshcat.geometry as mg

    vis["a/b"].set_object(mg.Box([1, 1, 1]))
    vis["a/b"].set_property("visible", False)
    vis["a/b"].set_object(mg.Sphere(1))  # like meshcat's server: a new object clears the properties
    assert node(w, "a/b").properties == []
    vis["a"].delete()
    assert "a" not in w.tree["meshcat"]
    with pytest.raises(InvalidInputError, match="float_precision"):
        ms.RecordingWindow(float_precision="half")
    with pytest.raises(Exception, match="no browser attached"):
        vis.open()


# ------------------------------------------------------------------------ CLI


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stratopt", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def plan_file(plan, tmp_path_factory) -> Path:
    return plan.save(tmp_path_factory.mktemp("plan") / "plan.json")


def test_cli_html_writes_page_and_reports_size(plan_file, tmp_path, capsys):
    out = tmp_path / "out.html"
    assert main(["view", str(plan_file), "--html", str(out), "--max-frames", "50", "--playback", "5"]) == 0
    line = capsys.readouterr().out.strip()
    size = out.stat().st_size
    assert line.startswith(f"wrote {out} (") and f"{size / 1e6:.2f} MB" in line
    assert "50 keyframes of 118 samples" in line and "5.0 s playback" in line


def _bad_inputs(tmp_path: Path, plan_file: Path) -> list[tuple[list[str], str]]:
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{not json")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"schema": "other/9"}))
    out = str(tmp_path / "o.html")
    return [
        (["view", str(tmp_path / "missing.json"), "--html", out], "does not exist"),
        (["view", str(bad_json), "--html", out], "is not valid JSON"),
        (["view", str(wrong), "--html", out], "unsupported plan schema 'other/9'; expected 'stratopt.plan/1'"),
        (["view", str(plan_file), "--html", str(tmp_path / "nodir" / "o.html")], "directory"),
        (["view", str(plan_file), "--html", str(tmp_path)], "is a directory; give a file name"),
        (["view", str(plan_file)], "one of the arguments --html --serve is required"),
        (["view", str(plan_file), "--html", out, "--serve"], "not allowed with argument"),
        (["view", str(plan_file), "--html", out, "--max-frames", "1"], "must be an integer >= 2"),
        (["view", str(plan_file), "--html", out, "--playback", "-2"], "must be a number of seconds > 0"),
        (["view", str(plan_file), "--html", out, "--sample", "500"], "sample index must be an integer in [0, 118)"),
        (["view", str(plan_file), "--html", out, "--port", "7001"], "--port and --timeout apply to --serve only"),
        (["view", str(plan_file), "--serve", "--port", "70000"], "must be an integer port in [1, 65535]"),
    ]


def test_cli_bad_input_one_line_exit_2_no_file(plan_file, tmp_path, capsys):
    for args, message in _bad_inputs(tmp_path, plan_file):
        before = sorted(tmp_path.iterdir())
        try:
            code = main(args)
        except SystemExit as exc:  # argparse usage errors
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2, (args, err)
        assert len(err.strip().splitlines()) == 1 and message in err, (args, err)
        assert "Traceback" not in err
        assert sorted(tmp_path.iterdir()) == before, args  # no partial output, no temp file


def test_cli_bad_input_as_a_process(plan_file, tmp_path):
    r = run_cli("view", str(plan_file), "--html", str(tmp_path / "nodir" / "o.html"))
    assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        f"stratopt view: error: cannot write '{tmp_path}/nodir/o.html': directory '{tmp_path}/nodir' does not exist"
    ]


def test_cli_default_max_frames_in_step():
    from stratopt.cli import view

    assert view._DEFAULT_MAX_FRAMES == ms.DEFAULT_MAX_FRAMES


# ---------------------------------------------------------------------- serve


def _listening_sockets(pid: int) -> list[tuple[str, str, int]]:
    """(family, hex address, port) of the TCP sockets process ``pid`` listens on (Linux /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        m = re.fullmatch(r"socket:\[(\d+)\]", target)
        if m:
            inodes.add(m.group(1))
    out = []
    for family in ("tcp", "tcp6"):
        with open(f"/proc/net/{family}") as fh:
            next(fh)
            for line in fh:
                cols = line.split()
                addr, port = cols[1].split(":")
                if cols[3] == "0A" and cols[9] in inodes:  # 0A: LISTEN
                    out.append((family, addr, int(port, 16)))
    return out


def start_server(plan_file: Path, *extra: str, timeout: float = 120):
    """``stratopt view --serve`` in a subprocess; returns (process, web url) once it prints the address."""
    proc = subprocess.Popen([sys.executable, "-m", "stratopt", "view", str(plan_file), "--serve",
                             "--timeout", str(timeout), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()  # serve() flushes the address line before blocking
    m = re.search(r"(http://127\.0\.0\.1:(\d+)/static/)", line)
    if not m:
        proc.kill()
        raise AssertionError(f"no address printed: {line!r} {proc.stderr.read()!r}")
    return proc, m.group(1)


def stop_server(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_serve_listens_on_loopback_only_and_sends_the_scene(plan, plan_file):
    proc, url = start_server(plan_file)
    try:
        port = int(url.rsplit(":", 1)[1].split("/")[0])
        socks = _listening_sockets(proc.pid)
        assert len(socks) == 2, socks  # the web page/websocket and meshcat's ZMQ socket
        assert all(fam == "tcp" and addr == "0100007F" for fam, addr, _ in socks), socks  # 127.0.0.1, no IPv6
        assert port in [p for *_, p in socks]
        opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
        page = opener.open(url, timeout=10).read().decode()
        assert "MeshCat.Viewer" in page

        _, w = recorded(plan)
        expected = [(c["type"], c["path"]) for c in decoded(w)]

        async def receive() -> list[dict]:
            import tornado.websocket

            conn = await tornado.websocket.websocket_connect(f"ws://127.0.0.1:{port}/")
            msgs = []
            for _ in expected:
                msg = await asyncio.wait_for(conn.read_message(), timeout=10)
                msgs.append(umsgpack.unpackb(msg))
            conn.close()
            return msgs

        got = asyncio.run(receive())
        assert [(c["type"], c["path"]) for c in got] == expected  # same scene, animation last
    finally:
        stop_server(proc)


def test_serve_stops_after_timeout(plan_file):
    t0 = time.monotonic()
    r = run_cli("view", str(plan_file), "--serve", "--timeout", "1")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0].startswith("serving the plan at http://127.0.0.1:")
    assert r.stdout.splitlines()[-1] == "stopped serving"
    assert time.monotonic() - t0 < 60


def test_serve_port_in_use_is_one_line(plan_file):
    proc, url = start_server(plan_file)
    try:
        port = url.rsplit(":", 1)[1].split("/")[0]
        r = run_cli("view", str(plan_file), "--serve", "--port", port, "--timeout", "1")
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert r.stderr.strip().splitlines() == [
            f"stratopt view: error: cannot listen on 127.0.0.1:{port}: Address already in use; "
            "choose another port or omit it"
        ]
    finally:
        stop_server(proc)
