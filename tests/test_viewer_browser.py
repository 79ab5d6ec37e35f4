"""The exported page in a real browser: headless Chromium renders the plan's scene.

Chromium (Debian package ``chromium``) is a system dependency of this test, installed
by ``.ci/run`` when missing: without it the test *fails* with the command to install
it (a skipped core test would hide a broken set-up).

How a screenshot is judged (800 x 600, software WebGL through SwiftShader):

* an *empty* page (same background, camera and legend, no plan objects) is the
  reference canvas; the scene must change a good part of it;
* ablations locate the parts: the same page with the hand hidden, and with the object
  hidden; the pixels that change are the hand's and the object's.  The object region
  must be large and egg-coloured (yellow: red well above blue), the hand region
  present and darker (its grey-blue links);
* contact markers: green pixels at sample 0 (four fingers in contact); while finger 1
  relocates, orange pixels appear and green ones go;
* the timeline plays: a page playing the whole plan once ends on the same picture as
  the static page of the last sample, and that picture differs from sample 0;
* ``stratopt view --serve`` in the browser shows the same scene as the exported page.

The fixture is ``make_plan(posture="elbow_up", link_radius=0.03)``: links six times
thicker than the project's default (0.005, chosen for the clearance check), so that
the hand covers enough pixels at 800x600 to be told from the background; the viewer
draws whatever the URDF says, so this tests the same code path.

Measured once on that fixture: the scene changes 22 % of the pixels, the
object region is 20 % (median RGB 200, 186, 142), the hand region 2.6 % (median 111,
119, 124); the thresholds below sit well inside those numbers.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from stratopt.io import write_text_atomic
from stratopt.viz import meshcat_scene as ms
from tests.plan_factory import make_plan
from tests.test_viewer import start_server, stop_server

#: the flags that work on this machine (software GL, no network, virtual time)
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--virtual-time-budget=5000", "--window-size=800,600")
INSTALL_HINT = "apt-get update && apt-get install -y chromium"


@pytest.fixture(scope="module")
def chromium() -> str:
    path = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
    if path is None:
        pytest.fail(f"headless Chromium is needed for the viewer test and is not installed; run: {INSTALL_HINT} "
                    "(.ci/run installs it)", pytrace=False)
    return path


def screenshot(chromium: str, url: str, png: Path) -> np.ndarray:
    """RGB screenshot (600, 800, 3) of ``url``."""
    profile = png.with_suffix(".profile")
    r = subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}", url],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0 and png.is_file(), f"chromium failed ({r.returncode}): {r.stderr[-2000:]}"
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape == (600, 800, 3)
    return img


def shoot_pages(chromium: str, pages: dict[str, str], tmp: Path) -> dict[str, np.ndarray]:
    """Write each page and screenshot them, one browser per CPU (at most four) at a time.

    Virtual time makes each picture independent of the load."""
    urls = {}
    for name, page in pages.items():
        write_text_atomic(tmp / f"{name}.html", page)
        urls[name] = (tmp / f"{name}.html").as_uri()
    with ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1))) as pool:
        futures = {n: pool.submit(screenshot, chromium, u, tmp / f"{n}.png") for n, u in urls.items()}
        return {n: f.result() for n, f in futures.items()}


def page(plan, *, empty: bool = False, hide: str | None = None, **show) -> str:
    scene = ms.PlanScene(plan, **{k: show.pop(k) for k in list(show) if k in ("playback_seconds",)})
    vis = ms.recording_visualizer()
    if empty:
        scene.setup_view(vis)
        vis.window.legend_html = scene.legend_html()
    else:
        scene.show(vis, **show)
        if hide:
            vis[f"plan/{hide}"].set_property("visible", False)
    return vis.static_html()


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels whose colour differs by more than 24/255 in some channel, (600, 800) bool."""
    return np.abs(a - b).max(axis=-1) > 24


def green(img: np.ndarray) -> int:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.count_nonzero((g - r > 60) & (g - b > 40)))


def orange(img: np.ndarray) -> int:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.count_nonzero((r - g > 60) & (g - b > 40) & (r > 180)))


FIXTURE = {"posture": "elbow_up", "link_radius": 0.03}  # see the module docstring
RELOCATING = 60  # a sample of make_plan() where finger 1 is in the air (z_1 done, v_1 starting)


@pytest.fixture(scope="module")
def shots(chromium, tmp_path_factory) -> dict[str, np.ndarray]:
    """Every exported page's screenshot, taken in one parallel batch."""
    plan = make_plan(**FIXTURE)
    turn = make_plan(angle_deg=30, dv=0.4, lift=0.3, **FIXTURE)  # its last pose clearly differs from the first
    assert not plan.in_contact[RELOCATING, 0]
    return shoot_pages(chromium, {
        "empty": page(plan, empty=True),
        "scene": page(plan, autoplay=False),
        "no_hand": page(plan, autoplay=False, hide="hand"),
        "no_object": page(plan, autoplay=False, hide="object"),
        "relocating": page(plan, autoplay=False, sample=RELOCATING),
        "first": page(turn, autoplay=False, playback_seconds=1.0),
        "last": page(turn, autoplay=False, sample=turn.n_samples - 1, playback_seconds=1.0),
        # starts at sample 0 and plays for 1 s of the 5 s virtual-time budget, once
        "played": page(turn, autoplay=True, loop=False, playback_seconds=1.0),
    }, tmp_path_factory.mktemp("pages"))


def test_exported_page_draws_the_scene(shots):
    empty, scene = shots["empty"], shots["scene"]
    # the reference is a rendered canvas (WebGL works): the background gradient is drawn
    assert empty[5, 400].sum() > empty[590, 400].sum() + 30
    assert changed(empty, scene).mean() > 0.10  # measured 0.22
    obj = changed(scene, shots["no_object"])
    assert obj.mean() > 0.08  # measured 0.20
    px = scene[obj]
    assert np.mean(px[:, 0] - px[:, 2] > 30) > 0.8  # egg-coloured: yellow over the grey background
    hand = changed(scene, shots["no_hand"])
    assert hand.mean() > 0.01  # measured 0.026
    assert np.median(scene[hand].sum(axis=1)) < 3 * 160  # the grey-blue links, darker than the background
    # contact markers (the legend's two dots are in every page, the empty one too):
    # four green markers at sample 0, then finger 1's turns orange
    assert green(scene) - green(empty) > 400  # measured 872
    assert orange(shots["relocating"]) - orange(scene) > 80  # measured 161
    assert green(scene) - green(shots["relocating"]) > 50  # measured 97


def test_timeline_plays_to_the_last_sample(shots):
    assert changed(shots["first"], shots["last"]).mean() > 0.02  # measured 0.058
    assert changed(shots["played"], shots["last"]).mean() < 0.002  # measured 0.0001


def test_served_page_shows_the_same_scene(chromium, shots, tmp_path):
    plan_file = make_plan(**FIXTURE).save(tmp_path / "plan.json")
    proc, url = start_server(plan_file, "--no-autoplay")
    try:
        served = screenshot(chromium, url, tmp_path / "served.png")
    finally:
        stop_server(proc)
    top = slice(0, 520)  # the served page (meshcat's own) has no legend box at the bottom left
    assert changed(served[top], shots["scene"][top]).mean() < 0.005
    assert green(served) > 400
