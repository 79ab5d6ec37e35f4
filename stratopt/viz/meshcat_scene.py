r"""Meshcat review scene of a :class:`~stratopt.plan.Plan`, animated on meshcat's timeline.

What is drawn, under ``/meshcat/plan`` (the palm frame K_p is meshcat's world frame):

==============================  ==============================================================
path                            content
==============================  ==============================================================
``plan/hand/visuals/<geom>``    the hand's VISUAL geometry from ``plan.hand_urdf``, drawn by
                                Pinocchio's ``MeshcatVisualizer`` (primitives, or STL/DAE/OBJ
                                meshes found through ``plan.package_dirs``)
``plan/object``                 the object surface (``plan.surface_object().mesh()``),
                                semi-transparent, posed at (``object_rotation``,
                                ``object_position``)
``plan/object/frame``           the object frame K_o (a triad, moves with the object)
``plan/palm_frame``             the palm frame K_p (a triad: x red, y green, z blue)
``plan/contacts/finger<i>``     a sphere at the point of fingertip i nearest the object
                                (:attr:`PlanScene.marker_positions`, from
                                :func:`~stratopt.viz.contacts.contact_points`): green
                                (:data:`COLOR_IN_CONTACT`) while ``in_contact``, orange
                                (:data:`COLOR_RELOCATING`) while the finger relocates;
                                drawn on top of everything, so never hidden
``plan/traces/finger<i>``       the path of that point in the palm frame (a polyline of at
                                most about :data:`DEFAULT_MAX_TRACE_POINTS` samples), green
                                where the finger is in contact, orange where it relocates
==============================  ==============================================================

Markers and traces are not at the fingertip frame (``fingertips_palm``) but at the
fingertip's point nearest the object: for a hand with fingertip spheres
(``plan.tip_radius`` > 0, the Allegro hand) the frame is the sphere's centre, inside
the fingertip and ``tip_radius`` off the object, while the contact is on the object's
surface.  For point fingertips (the paper's hand) the two coincide and
``fingertips_palm`` is used as it is.

The animation (:meth:`PlanScene.animation`) has one clip per moving node, all spanning
the same playback interval, so looping stays in step.  Keyframes are a subsample of
the plan's samples (:func:`keyframe_indices`: at most ``max_frames``, the samples next
to every contact or active-input change always kept); three.js interpolates between
them (positions linearly, rotations by slerp).  Contact states are boolean tracks keyed
at the exact samples where they change, so colours switch at the right time whatever
the subsampling.  Plan time maps linearly to playback time
(:func:`default_playback_seconds`).

The scene is recorded by a :class:`RecordingWindow` (no server), which turns it into a
self-contained page (:func:`export_html`) or feeds a live server bound to 127.0.0.1
only (:func:`serve`).  meshcat 0.3.2's own server listens on every interface for its
web page; :class:`LoopbackBridge` binds it to the loopback interface.
"""

from __future__ import annotations

import asyncio
import contextlib
import html as _html
import io
import math
import re
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import pinocchio as pin
import tornado.web
import umsgpack
from meshcat.animation import Animation
from meshcat.servers import zmqserver
from meshcat.servers.tree import SceneTree, find_node, walk

from stratopt.errors import InvalidInputError, PlanFormatError, StratoptError
from stratopt.io import check_writable, write_text_atomic
from stratopt.plan import Plan
from stratopt.viz.contacts import contact_points
from stratopt.viz.html import page_html, remote_urls

__all__ = [
    "PlanScene",
    "RecordingWindow",
    "LoopbackBridge",
    "ExportResult",
    "recording_visualizer",
    "build_scene",
    "animate_plan",
    "scene_html",
    "export_html",
    "serve",
    "keyframe_indices",
    "default_playback_seconds",
    "ordered_commands",
    "SCENE_ROOT",
    "DEFAULT_MAX_FRAMES",
    "DEFAULT_MAX_TRACE_POINTS",
    "MIN_PLAYBACK_SECONDS",
    "MAX_PLAYBACK_SECONDS",
    "COLOR_IN_CONTACT",
    "COLOR_RELOCATING",
    "COLOR_OBJECT",
    "OBJECT_OPACITY",
]

#: meshcat path (under ``/meshcat``) of everything the scene draws.
SCENE_ROOT = "plan"
#: default cap on animation keyframes (each costs about 2.6 kB of HTML for the paper's hand).
DEFAULT_MAX_FRAMES = 240
#: default cap on the points of each fingertip trace.
DEFAULT_MAX_TRACE_POINTS = 1000
#: default playback is the plan's own duration, stretched to at least this [s] ...
MIN_PLAYBACK_SECONDS = 8.0
#: ... and shrunk to at most this [s].
MAX_PLAYBACK_SECONDS = 60.0
#: contact sphere and trace colour while a finger touches the object (0xRRGGBB).
COLOR_IN_CONTACT = 0x1FA637
#: contact sphere and trace colour while a finger relocates (0xRRGGBB).
COLOR_RELOCATING = 0xFF8000
#: object surface colour (0xRRGGBB), drawn with opacity :data:`OBJECT_OPACITY`.
COLOR_OBJECT = 0xD9A400
OBJECT_OPACITY = 0.4
#: background gradient (top, bottom), RGB in [0, 1].
BACKGROUND = ([0.98, 0.98, 0.98], [0.80, 0.82, 0.86])
#: direction from the palm origin to the camera, palm frame (normalised on use).
CAMERA_DIRECTION = (1.0, -1.35, 0.95)


def _marker_material(color: int) -> mg.MeshLambertMaterial:
    """An opaque-looking material drawn over everything: markers stay visible inside a
    fingertip mesh or behind a link (transparent pass, no depth test, front faces only)."""
    return mg.MeshLambertMaterial(color=color, opacity=1.0, transparent=True, side=0, depthTest=False)


def _rgb(color: int) -> list[float]:
    return [((color >> s) & 0xFF) / 255.0 for s in (16, 8, 0)]


# ---------------------------------------------------------------------- recording


def ordered_commands(tree) -> list[bytes]:
    """The packed commands of a meshcat scene tree, animations last.

    Parameters
    ----------
    tree : meshcat.servers.tree.TreeNode
        A tree as meshcat's server keeps it (objects, properties, transform and
        animation per node, each a msgpack blob).

    Returns
    -------
    list of bytes
        Per node, depth first: its object, its properties, its transform; then every
        animation, so that an animation finds the nodes it drives already built.
    """
    out: list[bytes] = []
    animations: list[bytes] = []
    for node in walk(tree):
        if node.object is not None:
            out.append(node.object)
        out.extend(node.properties)
        if node.transform is not None:
            out.append(node.transform)
        if node.animation is not None:
            animations.append(node.animation)
    return out + animations


class RecordingWindow:
    """A meshcat window that records the scene instead of talking to a server.

    Pass it as ``meshcat.Visualizer(window=RecordingWindow())`` (or use
    :func:`recording_visualizer`): every command is packed as meshcat's server would
    receive it and stored in a scene tree with the server's rules (``set_object``
    clears the node's properties; ``delete`` drops the subtree).
    ``Visualizer.static_html()`` then returns a self-contained page (:func:`page_html`).

    Parameters
    ----------
    float_precision : {"single", "double"}
        How floats are packed.  ``"single"`` (float32, the precision three.js renders
        with) halves the size of animation tracks.
    title, legend_html : str
        Page title and legend box of :meth:`get_scene`.
    """

    web_url = None
    zmq_url = None

    def __init__(self, float_precision: str = "single", title: str = "meshcat", legend_html: str = ""):
        if float_precision not in ("single", "double"):
            raise InvalidInputError(f"float_precision must be 'single' or 'double', got {float_precision!r}")
        self.float_precision = float_precision
        self.title = title
        self.legend_html = legend_html
        self.tree = SceneTree()
        self.n_commands = 0

    def send(self, command) -> None:
        """Record one meshcat command (anything with a ``lower()`` giving type and path)."""
        data = command.lower()
        blob = umsgpack.packb(data, force_float_precision=self.float_precision)
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = blob
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = blob
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(blob)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = blob
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise InvalidInputError(
                f"a RecordingWindow records set_object, set_transform, set_property, set_animation "
                f"and delete; got {kind!r}"
            )
        self.n_commands += 1

    def commands(self) -> list[bytes]:
        """The recorded scene as packed commands (:func:`ordered_commands`)."""
        return ordered_commands(self.tree)

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene."""
        return page_html(self.commands(), title=self.title, legend_html=self.legend_html)

    def _no_browser(self, *args, **kwargs):
        raise StratoptError("a RecordingWindow has no browser attached: use static_html() or serve()")

    open = wait = get_image = _no_browser

    def close(self) -> None:
        """Nothing to close (no server)."""


def recording_visualizer(**window_options) -> meshcat.Visualizer:
    """A ``meshcat.Visualizer`` on a fresh :class:`RecordingWindow` (no server, no port)."""
    return meshcat.Visualizer(window=RecordingWindow(**window_options))


# ----------------------------------------------------------------- subsampling


def keyframe_indices(plan: Plan, max_frames: int = DEFAULT_MAX_FRAMES) -> np.ndarray:
    """Sample indices used as animation keyframes.

    All samples if there are at most ``max_frames``; otherwise exactly ``max_frames``:
    the first and last sample, the two samples on either side of every change of a
    finger's contact state or of the active input, and samples evenly spaced (by index)
    among the others filling the budget.

    Parameters
    ----------
    plan : Plan
        T samples.
    max_frames : int
        Cap K <= max_frames (>= 2).  If the change samples alone exceed it, they are
        thinned evenly (then K may fall short of the cap).

    Returns
    -------
    ndarray of int, shape (K,)
        Strictly increasing indices in [0, T).
    """
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 2:
        raise InvalidInputError(f"max_frames must be an integer >= 2, got {max_frames!r}")
    T = plan.n_samples
    if T <= max_frames:
        return np.arange(T)
    change = np.any(plan.in_contact[1:] != plan.in_contact[:-1], axis=1)
    active = np.asarray(plan.active_input, dtype=object)
    change |= active[1:] != active[:-1]
    k = np.nonzero(change)[0] + 1
    must = np.unique(np.concatenate([[0, T - 1], k - 1, k]))
    if len(must) >= max_frames:
        pick = np.round(np.linspace(0, len(must) - 1, max_frames)).astype(int)
        return np.unique(must[pick])
    # fill the budget with samples evenly spaced among the others: K == max_frames exactly
    # (there are T - len(must) >= budget candidates, so the rounded picks are distinct)
    budget = max_frames - len(must)
    others = np.setdiff1d(np.arange(T), must)
    pick = np.round(np.linspace(0, len(others) - 1, budget)).astype(int) if budget else np.zeros(0, int)
    return np.union1d(must, others[pick])


def default_playback_seconds(plan: Plan) -> float:
    """The plan's duration clipped to [:data:`MIN_PLAYBACK_SECONDS`, :data:`MAX_PLAYBACK_SECONDS`] [s].

    A single-sample plan has no animation (0).
    """
    if plan.n_samples < 2:
        return 0.0
    return float(min(max(plan.duration, MIN_PLAYBACK_SECONDS), MAX_PLAYBACK_SECONDS))


def _thin(n: int, n_max: int, keep: np.ndarray) -> np.ndarray:
    """Indices of a polyline of n points thinned to about n_max, keeping ``keep``."""
    if n <= n_max:
        return np.arange(n)
    even = np.round(np.linspace(0, n - 1, n_max)).astype(int)
    return np.union1d(even, keep)


# ------------------------------------------------------------------ hand models


def _package_dirs(plan: Plan) -> list[str]:
    """Folders to resolve the URDF's ``package://PKG/...`` meshes in.

    The existing ``plan.package_dirs`` (for an Allegro plan, also the installed
    example-robot-data's folder), each followed by the parent of any ancestor named
    like a package of the URDF: Pinocchio looks for ``<dir>/PKG/...``, so a folder
    *inside* the package (e.g. ``.../share/example-robot-data/robots``) is completed by
    ``.../share``.
    """
    given = [Path(d) for d in plan.package_dirs]
    if "package://" in plan.hand_urdf and plan.hand_name.startswith("allegro"):
        side = "left" if "left" in plan.hand_name else "right"
        try:
            from hand_models import allegro_package_dir

            given.append(allegro_package_dir(side))
        except StratoptError:
            pass
    packages = set(re.findall(r"package://([^/\"'\s]+)/", plan.hand_urdf))
    dirs: list[str] = []
    for d in given:
        if not d.is_dir():
            continue
        for cand in [d] + [a.parent for a in (d, *d.parents) if a.name in packages]:
            if str(cand) not in dirs:
                dirs.append(str(cand))
    return dirs


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _hand_models(plan: Plan) -> tuple[pin.Model, pin.GeometryModel]:
    """Pinocchio model and VISUAL geometry of the plan's hand; :class:`PlanFormatError` if unusable."""
    try:
        model = pin.buildModelFromXML(plan.hand_urdf)
    except Exception as err:  # Pinocchio raises RuntimeError/ValueError on bad XML
        raise PlanFormatError(
            f"plan field 'hand_urdf' is not a URDF Pinocchio can load: {_first_line(err)}") from err
    dirs = _package_dirs(plan)
    try:
        visual = pin.buildGeomFromUrdfString(model, plan.hand_urdf, pin.GeometryType.VISUAL, package_dirs=dirs)
    except Exception as err:
        searched = ", ".join(repr(d) for d in dirs) or "none"
        raise PlanFormatError(
            f"the hand's visual geometry could not be loaded ({_first_line(err)}); package dirs searched: "
            f"{searched}; plan field 'package_dirs' must list the folders where package:// meshes resolve"
        ) from err
    if plan.q.shape[1] != model.nq:
        raise PlanFormatError(
            f"plan field 'q' has {plan.q.shape[1]} columns but the hand in 'hand_urdf' has nq = {model.nq}"
        )
    return model, visual


# ------------------------------------------------------------------------ scene


class PlanScene:
    r"""The meshcat scene of a :class:`~stratopt.plan.Plan` (see the module docstring).

    Parameters
    ----------
    plan : Plan
        T samples, F fingers.
    max_frames : int
        Cap on animation keyframes (:func:`keyframe_indices`).
    playback_seconds : float, optional
        Length of the animation [s]; default :func:`default_playback_seconds`.
        Plan time t maps to playback time (t - t_0) * playback_seconds / duration.
    max_trace_points : int
        Cap on the points of each fingertip trace.
    mesh_resolution : (int, int)
        ``(n_u, n_v)`` of the object mesh (:meth:`Surface.mesh`).
    contact_radius : float, optional
        Radius of the contact spheres, palm-frame units; default 4 % of :attr:`radius`.

    Attributes
    ----------
    frames : ndarray of int, shape (K,)
        Keyframe sample indices.
    playback_times : ndarray, shape (T,)
        Playback time of every sample [s].
    radius : float
        Radius about the palm origin of a ball holding the object and the hand at
        sample 0 and every fingertip sample.
    marker_positions : ndarray, shape (T, F, 3)
        Palm-frame positions of the contact markers and traces: the point of each
        fingertip nearest the object (:func:`~stratopt.viz.contacts.contact_points`;
        ``plan.fingertips_palm`` for point fingertips).

    Raises
    ------
    PlanFormatError
        If the plan's URDF, meshes or surface cannot be loaded, or ``q`` does not fit
        the hand.
    InvalidInputError
        If an option is out of range.
    """

    def __init__(self, plan: Plan, *, max_frames: int = DEFAULT_MAX_FRAMES, playback_seconds: float | None = None,
                 max_trace_points: int = DEFAULT_MAX_TRACE_POINTS, mesh_resolution: tuple[int, int] = (32, 48),
                 contact_radius: float | None = None):
        if not isinstance(plan, Plan):
            raise InvalidInputError(f"PlanScene needs a Plan, got {type(plan).__name__}")
        self.plan = plan
        self.frames = keyframe_indices(plan, max_frames)
        if isinstance(max_trace_points, bool) or not isinstance(max_trace_points, (int, np.integer)) \
                or max_trace_points < 2:
            raise InvalidInputError(f"max_trace_points must be an integer >= 2, got {max_trace_points!r}")
        self.max_trace_points = int(max_trace_points)
        if playback_seconds is None:
            playback_seconds = default_playback_seconds(plan)
        elif not (isinstance(playback_seconds, (int, float)) and math.isfinite(playback_seconds)
                  and playback_seconds > 0):
            raise InvalidInputError(f"playback_seconds must be a finite number > 0, got {playback_seconds!r}")
        self.playback_seconds = float(playback_seconds) if plan.n_samples > 1 else 0.0
        t = plan.times - plan.times[0]
        self.playback_times = t * (self.playback_seconds / plan.duration) if plan.duration > 0 else np.zeros_like(t)

        self.model, self.visual_model = _hand_models(plan)
        self.data = self.model.createData()
        self.visual_data = pin.GeometryData(self.visual_model)
        try:
            self.surface = plan.surface_object()
            self.object_mesh = self.surface.mesh(*mesh_resolution)
        except StratoptError:
            raise
        except Exception as err:
            raise PlanFormatError(f"plan field 'surface' cannot be meshed: {_first_line(err)}") from err

        # palm-from-geometry placements at the keyframes, (K, G, 4, 4), without mesh scale
        self._keyframe_placements = np.array([self.geometry_placements(plan.q[k]) for k in self.frames])
        P = self._keyframe_placements
        self.moving_geometries = [g for g in range(P.shape[1]) if np.max(np.abs(P[:, g] - P[0, g])) > 1e-12]
        self.object_moves = bool(
            np.max(np.abs(plan.object_rotation - plan.object_rotation[0])) > 1e-12
            or np.max(np.abs(plan.object_position - plan.object_position[0])) > 1e-12
        )
        pts = [self.object_mesh.vertices @ plan.object_rotation[0].T + plan.object_position[0],
               plan.fingertips_palm.reshape(-1, 3), P[0, :, :3, 3]]
        self.radius = float(max(np.max(np.linalg.norm(np.vstack(pts), axis=1)), 1e-3))
        try:
            self.marker_positions = contact_points(plan)
        except StratoptError:
            raise
        except Exception as err:
            raise PlanFormatError(f"plan field 'fitted' cannot be mapped to the surface: {_first_line(err)}") from err
        if contact_radius is None:
            contact_radius = 0.04 * self.radius
        elif not (isinstance(contact_radius, (int, float)) and math.isfinite(contact_radius) and contact_radius > 0):
            raise InvalidInputError(f"contact_radius must be a finite number > 0, got {contact_radius!r}")
        self.contact_radius = float(contact_radius)
        self._viz = None

    # ------------------------------------------------------------ geometry
    def geometry_placements(self, q: np.ndarray) -> np.ndarray:
        """Palm-from-geometry transforms of every visual geometry at ``q``, shape (G, 4, 4).

        ``q`` has shape (nq,).  Mesh scale is not included (it is a static property
        of each node).
        """
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model, self.visual_data)
        return np.array([M.homogeneous for M in self.visual_data.oMg])

    def object_transform(self, k: int) -> np.ndarray:
        """Palm-from-object transform at sample ``k``, shape (4, 4)."""
        T = np.eye(4)
        T[:3, :3] = self.plan.object_rotation[k]
        T[:3, 3] = self.plan.object_position[k]
        return T

    def _path(self, *parts: str) -> str:
        return "/".join((SCENE_ROOT,) + parts)

    def hand_path(self, g: int) -> str:
        """Path (under ``/meshcat``) of visual geometry ``g``, as Pinocchio's visualizer names it."""
        return self._path("hand", "visuals", self.visual_model.geometryObjects[g].name)

    def contact_path(self, i: int, state: str | None = None) -> str:
        """Path of finger ``i``'s (1-based) contact marker node; with ``state`` ('in_contact'
        or 'relocating'), of one of its two spheres."""
        return self._path("contacts", f"finger{i}", *((state,) if state else ()))

    @property
    def object_path(self) -> str:
        """Path of the object node (its transform is the object pose)."""
        return self._path("object")

    # ------------------------------------------------------------------ view
    def camera_position(self) -> np.ndarray:
        """Camera position in the palm frame, shape (3,): along :data:`CAMERA_DIRECTION`,
        far enough that the ball of :attr:`radius` fits the vertical field of view (75 deg)."""
        d = np.asarray(CAMERA_DIRECTION, dtype=float)
        d /= np.linalg.norm(d)
        return d * (1.15 * self.radius / math.sin(math.radians(75.0 / 2)))

    def setup_view(self, vis: meshcat.Visualizer) -> None:
        """Background, camera, and meshcat's own helpers hidden (its world axes, which the
        palm frame triad replaces, and its ground grid, which would cut through the object
        at the palm plane z = 0)."""
        top, bottom = BACKGROUND
        vis["/Background"].set_property("top_color", list(top))
        vis["/Background"].set_property("bottom_color", list(bottom))
        vis["/Axes"].set_property("visible", False)
        vis["/Grid"].set_property("visible", False)
        c = self.camera_position()
        # the camera node is rotated by +90 deg about x: local (x, y, z) = palm (x, z, -y)
        vis["/Cameras/default/rotated/<object>"].set_property("position", [float(c[0]), float(c[2]), float(-c[1])])

    # ---------------------------------------------------------------- build
    def build(self, vis: meshcat.Visualizer) -> None:
        """Create every object of the scene (static content); pose it with :meth:`pose`.

        Raises
        ------
        PlanFormatError
            If Pinocchio's visualizer could not draw a visual geometry of the hand.
        """
        from pinocchio.visualize import MeshcatVisualizer

        plan = self.plan
        viz = MeshcatVisualizer(self.model, None, self.visual_model, data=self.data, visual_data=self.visual_data)
        viz.initViewer(viewer=vis)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            viz.loadViewerModel(rootNodeName=self._path("hand"))
        failed = [str(w.message).splitlines()[0] for w in caught if issubclass(w.category, UserWarning)]
        if failed:
            raise PlanFormatError(f"the hand's visual geometry could not be drawn: {failed[0]}"
                                  + (f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""))
        self._viz = viz

        m = self.object_mesh
        vis[self.object_path].set_object(
            mg.TriangularMeshGeometry(m.vertices, m.faces),
            mg.MeshLambertMaterial(color=COLOR_OBJECT, opacity=OBJECT_OPACITY, transparent=True, side=0),
        )
        vis[self._path("object", "frame")].set_object(mg.triad(0.35 * self.radius))
        vis[self._path("palm_frame")].set_object(mg.triad(0.5 * self.radius))

        sphere = mg.Sphere(self.contact_radius)
        for i in range(1, plan.n_fingers + 1):
            for state, color in (("in_contact", COLOR_IN_CONTACT), ("relocating", COLOR_RELOCATING)):
                vis[self.contact_path(i, state)].set_object(sphere, _marker_material(color))
            vis[self._path("traces", f"finger{i}")].set_object(self._trace(i))

    def _trace(self, i: int) -> mg.Line:
        """Fingertip i's path as a polyline (at most about ``max_trace_points`` points, every
        contact change kept), each vertex coloured by the finger's contact state."""
        c = self.plan.in_contact[:, i - 1]
        change = np.nonzero(c[1:] != c[:-1])[0]
        idx = _thin(self.plan.n_samples, self.max_trace_points, np.concatenate([change, change + 1]))
        if len(idx) < 2:
            idx = np.concatenate([idx, idx])
        p = self.marker_positions[idx, i - 1]
        colors = np.where(c[idx][:, None], _rgb(COLOR_IN_CONTACT), _rgb(COLOR_RELOCATING))
        return mg.Line(
            mg.PointsGeometry(position=p.T.astype(np.float32), color=colors.T.astype(np.float32)),
            mg.LineBasicMaterial(vertexColors=True),
        )

    def pose(self, vis: meshcat.Visualizer, k: int = 0) -> None:
        """Set the static pose of sample ``k``: the page shows it before (or without) playback."""
        T = self.plan.n_samples
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not -T <= k < T:
            raise InvalidInputError(f"sample index must be an integer in [0, {T}), got {k!r}")
        k = int(k) % T
        if self._viz is None:
            raise StratoptError("PlanScene.pose needs build() first")
        self._viz.display(self.plan.q[k])
        vis[self.object_path].set_transform(self.object_transform(k))
        for i in range(1, self.plan.n_fingers + 1):
            vis[self.contact_path(i)].set_transform(mtf.translation_matrix(self.marker_positions[k, i - 1]))
            on = bool(self.plan.in_contact[k, i - 1])
            vis[self.contact_path(i, "in_contact")].set_property("visible", on)
            vis[self.contact_path(i, "relocating")].set_property("visible", not on)

    # ------------------------------------------------------------ animation
    def animation(self, vis: meshcat.Visualizer) -> Animation:
        """The plan on meshcat's timeline (keyframe times in playback seconds; clip fps 1).

        Every clip has keys at playback time 0 and :attr:`playback_seconds`.
        """
        plan = self.plan
        anim = Animation(default_framerate=1)
        taus = self.playback_times[self.frames]
        for kk, k in enumerate(self.frames):
            frame = anim.at_frame(vis, float(taus[kk]))
            P = self._keyframe_placements[kk]
            for g in self.moving_geometries:
                frame[self.hand_path(g)].set_transform(P[g])
            if self.object_moves:
                frame[self.object_path].set_transform(self.object_transform(k))
            for i in range(1, plan.n_fingers + 1):
                frame[self.contact_path(i)].set_property(
                    "position", "vector3", [float(x) for x in self.marker_positions[k, i - 1]])
        T = plan.n_samples
        for i in range(1, plan.n_fingers + 1):
            c = plan.in_contact[:, i - 1]
            keys = np.unique(np.concatenate([[0, T - 1], np.nonzero(c[1:] != c[:-1])[0] + 1]))
            for k in keys:
                frame = anim.at_frame(vis, float(self.playback_times[k]))
                frame[self.contact_path(i, "in_contact")].set_property("visible", "boolean", bool(c[k]))
                frame[self.contact_path(i, "relocating")].set_property("visible", "boolean", not bool(c[k]))
        return anim

    # ------------------------------------------------------------------ all
    def legend_html(self) -> str:
        """The page's legend: what the colours mean and what the animation holds."""
        p = self.plan
        esc = _html.escape

        def dot(color: int) -> str:
            return f'<span class="dot" style="background:#{color:06x}"></span>'

        head = (f"<b>{esc(p.method or 'plan')}</b> &middot; {esc(p.hand_name or '?')} hand &middot; "
                f"{esc(str(p.surface.get('kind', '?')))} &middot; {p.n_samples} samples, "
                f"{len(self.frames)} keyframes, {self.playback_seconds:.1f} s")
        return (f"{head}<br>{dot(COLOR_IN_CONTACT)}in contact &nbsp;{dot(COLOR_RELOCATING)}relocating"
                f" &nbsp;&middot; lines: fingertip traces &middot; triads: palm, object"
                f"<br>Open Controls &rarr; Animations: play, pause, time")

    def show(self, vis: meshcat.Visualizer, *, sample: int = 0, autoplay: bool = True, loop: bool = True) -> None:
        """View, objects, static pose of ``sample`` and the animation, on ``vis``.

        Parameters
        ----------
        autoplay : bool
            Start playing when the page loads.
        loop : bool
            Repeat forever (else play once and stop on the last sample).
        """
        self.setup_view(vis)
        self.build(vis)
        self.pose(vis, sample)
        if self.plan.n_samples > 1:
            vis.set_animation(self.animation(vis), play=bool(autoplay), repetitions=math.inf if loop else 1)
        window = vis.window
        if isinstance(window, RecordingWindow):
            window.title = f"stratopt plan: {self.plan.method or 'plan'} ({self.plan.hand_name or 'hand'})"
            window.legend_html = self.legend_html()


def build_scene(vis: meshcat.Visualizer, plan: Plan, *, sample: int = 0, **options) -> PlanScene:
    """Draw ``plan`` on ``vis`` posed at ``sample``, without animation; returns the :class:`PlanScene`.

    ``options`` go to :class:`PlanScene`.
    """
    scene = PlanScene(plan, **options)
    scene.setup_view(vis)
    scene.build(vis)
    scene.pose(vis, sample)
    return scene


def animate_plan(vis: meshcat.Visualizer, scene: PlanScene, *, autoplay: bool = True,
                 loop: bool = True) -> Animation:
    """Put ``scene``'s animation (built with :func:`build_scene` on ``vis``) on meshcat's timeline."""
    anim = scene.animation(vis)
    vis.set_animation(anim, play=bool(autoplay), repetitions=math.inf if loop else 1)
    return anim


# ------------------------------------------------------------------- export


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_html` wrote.

    Attributes
    ----------
    path : Path
    n_bytes : int
        Size of the page.
    n_samples, n_keyframes : int
        T, and the K samples used as keyframes.
    playback_seconds : float
    seconds : float
        Wall time of the export [s].
    """

    path: Path
    n_bytes: int
    n_samples: int
    n_keyframes: int
    playback_seconds: float
    seconds: float


def scene_html(plan: Plan, *, sample: int = 0, autoplay: bool = True, loop: bool = True,
               **options) -> tuple[str, PlanScene]:
    """The self-contained page of ``plan`` and its :class:`PlanScene` (``options`` go to it)."""
    scene = PlanScene(plan, **options)
    vis = recording_visualizer()
    scene.show(vis, sample=sample, autoplay=autoplay, loop=loop)
    return vis.static_html(), scene


def export_html(plan: Plan, path, *, sample: int = 0, autoplay: bool = True, loop: bool = True,
                **options) -> ExportResult:
    """Write the self-contained review page of ``plan`` to ``path`` (atomically).

    The page replays offline: the viewer script and every mesh are inline.

    Parameters
    ----------
    plan : Plan
    path : str or PathLike
        Output file; its folder must exist and be writable (checked before any work).
    sample : int
        Sample shown before playback (and kept if ``autoplay`` is False).
    autoplay, loop : bool
        See :meth:`PlanScene.show`.
    **options
        :class:`PlanScene` options (``max_frames``, ``playback_seconds``, ...).

    Raises
    ------
    InvalidInputError
        If ``path`` cannot be written, or an option is out of range.
    PlanFormatError
        If the plan's hand or surface cannot be drawn.
    """
    t0 = time.perf_counter()
    out = check_writable(path)
    page, scene = scene_html(plan, sample=sample, autoplay=autoplay, loop=loop, **options)
    urls = remote_urls(page)
    if urls:  # meshcat's bundle changed, or a mesh refers to the web: do not ship a page that would fetch
        raise StratoptError(f"the page would refer to remote resources ({', '.join(urls[:3])}); not written")
    write_text_atomic(out, page)
    return ExportResult(path=out, n_bytes=out.stat().st_size, n_samples=plan.n_samples,
                        n_keyframes=len(scene.frames), playback_seconds=scene.playback_seconds,
                        seconds=time.perf_counter() - t0)


# -------------------------------------------------------------------- serve


class _LoopbackApplication(tornado.web.Application):
    """A tornado Application whose ``listen`` binds 127.0.0.1 unless told otherwise."""

    http_server = None

    def listen(self, port, address="127.0.0.1", **kwargs):  # noqa: D102
        self.http_server = super().listen(port, address=address, **kwargs)
        return self.http_server


class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
    """meshcat's ZMQ/websocket server with its web page bound to 127.0.0.1 only.

    meshcat 0.3.2's ``ZMQWebSocketBridge`` binds its ZMQ socket to ``tcp://127.0.0.1``
    but its tornado app (page and websocket) to every interface; here the app listens
    on 127.0.0.1.  A browser that connects receives the scene tree with animations
    last (:func:`ordered_commands`).

    Parameters
    ----------
    port : int, optional
        Web port; default the first free one from 7000.

    Raises
    ------
    InvalidInputError
        If ``port`` is given and cannot be bound.
    """

    def __init__(self, port: int | None = None):
        try:
            asyncio.get_running_loop()
        except RuntimeError:  # tornado's IOLoop.current() wants an event loop to wrap
            asyncio.set_event_loop(asyncio.new_event_loop())
        try:
            # meshcat prints "Port: N in use, trying another..." while it searches
            with contextlib.redirect_stderr(io.StringIO()):
                super().__init__(port=port)
        except OSError as err:
            raise InvalidInputError(
                f"cannot listen on 127.0.0.1:{port}: {err.strerror or err}; choose another port or omit it"
            ) from err

    def make_app(self):  # noqa: D102
        return _LoopbackApplication([
            (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
             {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
            (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
        ])

    def send_scene(self, websocket):  # noqa: D102
        for blob in ordered_commands(self.tree):
            websocket.write_message(blob, binary=True)

    def close(self) -> None:
        """Stop listening and close the sockets."""
        server = getattr(self.app, "http_server", None)
        if server is not None:
            server.stop()
        for ws in list(self.websocket_pool):
            ws.close()
        self.zmq_stream.close()


def serve(plan: Plan, *, port: int | None = None, timeout: float | None = None, stream: TextIO | None = None,
          sample: int = 0, autoplay: bool = True, loop: bool = True, **options) -> str:
    """Serve ``plan``'s scene on http://127.0.0.1:PORT/static/ until Ctrl-C or ``timeout``.

    Prints the address (and the ZMQ address other meshcat clients can draw on) to
    ``stream`` (default stdout) and blocks.

    Parameters
    ----------
    port : int, optional
        Web port; default the first free one from 7000.
    timeout : float, optional
        Stop after this many seconds (for tests and scripts); default: run until Ctrl-C.
    sample, autoplay, loop, **options
        As for :func:`export_html`.

    Returns
    -------
    str
        The web address that was served.
    """
    if timeout is not None and not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
        raise InvalidInputError(f"timeout must be a finite number of seconds > 0, got {timeout!r}")
    if port is not None and (isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535):
        raise InvalidInputError(f"port must be an integer in [1, 65535], got {port!r}")
    stream = sys.stdout if stream is None else stream
    scene = PlanScene(plan, **options)
    vis = recording_visualizer()
    scene.show(vis, sample=sample, autoplay=autoplay, loop=loop)
    bridge = LoopbackBridge(port=port)
    bridge.tree = vis.window.tree
    url = bridge.web_url
    stream.write(f"serving the plan at {url} (meshcat zmq_url {bridge.zmq_url}); press Ctrl-C to stop\n")
    stream.flush()
    if timeout is not None:
        bridge.ioloop.call_later(timeout, bridge.ioloop.stop)
    try:
        bridge.ioloop.start()
    except KeyboardInterrupt:
        pass
    finally:
        bridge.close()
    return url
