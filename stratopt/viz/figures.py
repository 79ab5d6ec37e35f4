r"""Static figures of a :class:`~stratopt.plan.Plan` (matplotlib, PNG), analogs of Figs. 8, 11, 12 of [HLP]_.

* :func:`figure_orientation_and_fitted` — Fig. 11: the object orientation
  :math:`(\phi_x, \phi_y, \phi_z)` and finger 1's fitted coordinates (u, v, z) against
  time, the active fictitious input shaded.  Section 7 writes
  :math:`\omega_o = (\dot\phi_x, \dot\phi_y, \dot\phi_z)`, so :math:`\phi` is the
  integral of the palm-frame angular velocity: the sum of the rotation vectors of
  :math:`R_{k+1} R_k^T`.  For flows about one palm axis at a time (eq. 35) each
  component is exactly the fixed-axis angle turned about that axis.
* :func:`figure_joint_angles` — Fig. 12: the joint angles of one finger (and their
  rates, the "real inputs"), the active input shaded.
* :func:`figure_contacts_3d` — Fig. 8: the contact points in the object frame over a
  translucent mesh of the surface; each contact made (every contact interval's
  start) is marked with * , free fingertip paths are thin lines.

Everything is drawn with the Agg canvas (headless, no pyplot state) into memory and
written atomically, so a failure never leaves a partial PNG.  Contact points and
free paths (:func:`contact_points_object`) are recomputed with Pinocchio from
``plan.q`` for point fingertips (the paper's hand).  For fingertip spheres
(``plan.tip_radius`` > 0, the Allegro hand) the fingertip frame is the sphere's centre,
``tip_radius`` off the object, so the points drawn are instead each sphere's point
nearest the object, from ``plan.fitted`` on the surface
(:func:`stratopt.viz.contacts.contact_points`): on the surface while in contact.
The fitted coordinates shown are the plan's own (``plan.fitted``).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from stratopt.errors import InvalidInputError
from stratopt.io import check_writable, write_bytes_atomic
from stratopt.viz.contacts import contact_points

__all__ = [
    "FIGURE_NAMES",
    "contact_points_object",
    "figure_contacts_3d",
    "figure_joint_angles",
    "figure_orientation_and_fitted",
    "orientation_angles",
    "write_figures",
]

#: file names written by :func:`write_figures`.
FIGURE_NAMES = {
    "fig11": "fig11_orientation_fitted.png",
    "fig12": "fig12_joint_angles_finger{finger}.png",
    "fig08": "fig08_contacts_3d.png",
}

_DPI = 110
#: finger colours; red, green, blue are kept for the object rotation inputs about x, y, z.
_FINGER_COLORS = ("#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#e377c2", "#bcbd22", "#7f7f7f", "#000000")


def _new_figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    return write_bytes_atomic(path, buf.getvalue())


def _finger(plan, finger) -> int:
    if not isinstance(finger, (int, np.integer)) or not 1 <= finger <= plan.n_fingers:
        raise InvalidInputError(f"finger {finger!r} out of range; allowed 1..{plan.n_fingers}")
    return int(finger)


def orientation_angles(plan) -> np.ndarray:
    r"""(T, 3) :math:`\phi(t)` [rad]: the running sum of the palm-frame rotation vectors of :math:`R_{k+1} R_k^T`."""
    from scipy.spatial.transform import Rotation

    R = plan.object_rotation
    if plan.n_samples < 2:
        return np.zeros((plan.n_samples, 3))
    inc = Rotation.from_matrix(np.einsum("tij,tkj->tik", R[1:], R[:-1])).as_rotvec()
    return np.vstack([np.zeros(3), np.cumsum(inc, axis=0)])


def _spans(labels):
    """Runs (label, k_start, k_end) of equal consecutive labels."""
    out, start = [], 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            out.append((labels[start], start, k - 1))
            start = k
    return out


_OBJECT_COLORS = {"1": "#d62728", "2": "#2ca02c", "3": "#1f77b4"}


def _input_finger(name: str) -> int | None:
    """Finger of a fictitious input name ("z_2", "relocate_3" -> 2, 3), None for object inputs."""
    head, _, tail = name.rpartition("_")
    return int(tail) if head and tail.isdigit() and not head.startswith(("w_o", "v_o")) else None


def _input_color(name: str):
    if name.startswith(("w_o", "v_o")):
        return _OBJECT_COLORS.get(name[-1], "#b8860b")  # "w_o" (all axes at once): dark gold
    f = _input_finger(name)
    return _FINGER_COLORS[(f - 1) % len(_FINGER_COLORS)] if f else "#7f7f7f"


def _input_order(name: str):
    f = _input_finger(name)
    return (0 if f is None else f, name)


def _span_times(plan, a: int, b: int) -> tuple[float, float]:
    # a sample's active input drives the motion from the previous sample to it
    t = plan.times
    return (t[a - 1] if a > 0 else t[a]), t[b]


def _shade(axes, plan, finger: int | None):
    """Shade the object inputs' spans and ``finger``'s own inputs' spans on every axis (one collection per colour)."""
    groups: dict[tuple, list] = {}
    for label, a, b in _spans(plan.active_input):
        if not label:
            continue
        f = _input_finger(label)
        if f is not None and f != finger:
            continue
        t0, t1 = _span_times(plan, a, b)
        key = (_input_color(label), 0.13) if f is None else ("0.5", 0.2)
        groups.setdefault(key, []).append((t0, max(t1 - t0, 1e-12)))
    for ax in axes:
        for (color, alpha), ranges in groups.items():
            ax.broken_barh(ranges, (0, 1), transform=ax.get_xaxis_transform(), color=color, alpha=alpha, lw=0)


def _gantt(ax, plan) -> None:
    """One row per fictitious input, a bar where it is active (only one at a time in Σ_fitted)."""
    names = sorted({a for a in plan.active_input if a}, key=_input_order)
    ranges: dict[str, list] = {n: [] for n in names}
    for label, a, b in _spans(plan.active_input):
        if label:
            t0, t1 = _span_times(plan, a, b)
            ranges[label].append((t0, max(t1 - t0, 1e-12)))
    for k, n in enumerate(names):
        ax.broken_barh(ranges[n], (k - 0.4, 0.8), color=_input_color(n))
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names, fontsize=7)
    ax.set_ylim(-0.6, len(names) - 0.4)
    ax.invert_yaxis()
    ax.set_ylabel("active\ninput", fontsize=9)
    ax.grid(True, axis="x", alpha=0.3)


def figure_orientation_and_fitted(plan, path: str | os.PathLike, finger: int = 1) -> Path:
    """Fig. 11 analog: phi_x, phi_y, phi_z [deg] and (u, v, z) of ``finger`` against time; returns the path."""
    finger = _finger(plan, finger)
    check_writable(path)
    t = plan.times
    phi = np.degrees(orientation_angles(plan))
    uvz = plan.fitted[:, finger - 1]
    v = np.unwrap(uvz[:, 1])
    n_inputs = len({a for a in plan.active_input if a})
    fig = _new_figure(9.0, 10.5 + 0.12 * n_inputs)
    axes = fig.subplots(7, 1, sharex=True, gridspec_kw={"height_ratios": [max(1.0, 0.12 * n_inputs)] + [1.0] * 6})
    _gantt(axes[0], plan)
    axes = axes[1:]
    series = [
        (phi[:, 0], r"$\phi_x$ [deg]"), (phi[:, 1], r"$\phi_y$ [deg]"), (phi[:, 2], r"$\phi_z$ [deg]"),
        (uvz[:, 0], f"$u_{finger}$ [rad]"), (v, f"$v_{finger}$ [rad]"), (uvz[:, 2], f"$z_{finger}$ [length]"),
    ]
    _shade(axes, plan, finger)
    for ax, (y, label) in zip(axes, series):
        ax.plot(t, y, color="k", lw=1.2)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Object orientation and finger {finger}'s fitted coordinates ({plan.method})\n"
                 f"shaded: object inputs (w_o1 red, w_o2 green, w_o3 blue, w_o gold), finger {finger}'s inputs (gray)", fontsize=10)
    fig.subplots_adjust(left=0.12, right=0.97, top=0.94, bottom=0.05, hspace=0.15)
    return _save(fig, path)


def figure_joint_angles(plan, path: str | os.PathLike, finger: int = 1) -> Path:
    """Fig. 12 analog: ``finger``'s joint angles [deg] and rates [rad/s] against time; returns the path."""
    finger = _finger(plan, finger)
    check_writable(path)
    hand = plan.hand()
    f = hand.finger(finger)
    t = plan.times
    q = plan.q[:, f.idx_q]
    qd = np.gradient(q, t, axis=0) if plan.n_samples > 1 else np.zeros_like(q)
    n = f.n_joints
    fig = _new_figure(11.0, 2.2 * n + 1.4)
    axes = np.atleast_2d(fig.subplots(n, 2, sharex=True))
    _shade(axes.ravel(), plan, finger)
    for j in range(n):
        axes[j, 0].plot(t, np.degrees(q[:, j]), color="k", lw=1.2)
        axes[j, 0].set_ylabel(f"{f.joint_names[j]}\n[deg]", fontsize=8)
        axes[j, 1].plot(t, qd[:, j], color="#444444", lw=1.0)
        axes[j, 1].set_ylabel("rate [rad/s]", fontsize=8)
        for ax in axes[j]:
            ax.grid(True, alpha=0.3)
    axes[0, 0].set_title("joint angles")
    axes[0, 1].set_title("joint rates (real inputs)")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle(f"Finger {finger} joints ({plan.method})\nshaded: object inputs (w_o1 red, w_o2 green, w_o3 blue, w_o gold), "
                 f"finger {finger}'s inputs (gray)", fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.88, bottom=0.08, hspace=0.2, wspace=0.3)
    return _save(fig, path)


def contact_points_object(plan) -> np.ndarray:
    """(T, F, 3) the point of every fingertip nearest the object, in the object frame.

    Point fingertips (``plan.tip_radius`` 0): the fingertip frames from Pinocchio FK of
    ``plan.q``.  Fingertip spheres: :func:`stratopt.viz.contacts.contact_points` (the
    sphere's point nearest the object, from ``plan.fitted``), not the sphere's centre.
    """
    if plan.tip_radius == 0:
        hand = plan.hand()
        tips = np.array([hand.fingertip_positions(q) for q in plan.q])
    else:
        tips = contact_points(plan)
    return np.einsum("tji,tfj->tfi", plan.object_rotation, tips - plan.object_position[:, None, :])


def figure_contacts_3d(plan, path: str | os.PathLike, mesh_resolution: tuple[int, int] = (24, 48)) -> Path:
    """Fig. 8 analog: contact points (object frame) over a translucent surface mesh; returns the path."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    check_writable(path)
    surface = plan.surface_object()
    mesh = surface.mesh(*mesh_resolution)
    tips = contact_points_object(plan)
    fig = _new_figure(8.0, 7.5)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    tri = mesh.vertices[mesh.faces]
    ax.add_collection3d(Poly3DCollection(tri, facecolor=(0.75, 0.78, 0.85, 0.18), edgecolor=(0.4, 0.45, 0.55, 0.25),
                                         linewidths=0.3))
    for i in range(plan.n_fingers):
        col = _FINGER_COLORS[i % len(_FINGER_COLORS)]
        starts = [a for a, _ in plan.contact_intervals(i + 1)]
        if starts:
            pts = tips[starts, i]
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=col, lw=0.8, ls=":")
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], marker="*", s=90, color=col, edgecolor="k", linewidths=0.5,
                       depthshade=False, label=f"finger {i + 1} contacts ({len(starts)})")
        free = ~plan.in_contact[:, i]
        if np.any(free):
            # free paths, with the contact points on either side so the lift and the landing show
            for label, a, b in _spans(list(free)):
                if not label:
                    continue
                a0, b1 = max(a - 1, 0), min(b + 1, plan.n_samples - 1)
                p = tips[a0:b1 + 1, i]
                ax.plot(p[:, 0], p[:, 1], p[:, 2], color=col, lw=0.9, alpha=0.8)
    r = float(surface.bounding_radius)
    for axis, c in zip(np.eye(3), ("r", "g", "b")):
        ax.plot(*np.column_stack([np.zeros(3), 0.4 * r * axis]), color=c, lw=1.5)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_zlim(-r, r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (object)")
    ax.set_ylabel("y (object)")
    ax.set_zlabel("z (object)")
    ax.view_init(elev=18, azim=-20)  # the x = +-y contacts project apart
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"Contact points in the object frame ({plan.method}); * = contact made, lines = free fingertips")
    return _save(fig, path)


def write_figures(plan, out_dir: str | os.PathLike, *, finger: int = 1) -> list[Path]:
    """Write the three figures into the existing directory ``out_dir``; returns their paths.

    Raises
    ------
    InvalidInputError
        If ``out_dir`` is not an existing writable directory or ``finger`` is out of range.
    """
    d = Path(out_dir)
    if not d.is_dir():
        raise InvalidInputError(f"figure directory {str(d)!r} does not exist; give an existing directory")
    finger = _finger(plan, finger)
    return [
        figure_orientation_and_fitted(plan, d / FIGURE_NAMES["fig11"], finger=finger),
        figure_joint_angles(plan, d / FIGURE_NAMES["fig12"].format(finger=finger), finger=finger),
        figure_contacts_3d(plan, d / FIGURE_NAMES["fig08"]),
    ]


def _main() -> None:  # pragma: no cover - manual use: python -m stratopt.viz.figures plan.json out_dir
    import sys

    from stratopt.plan import Plan

    for p in write_figures(Plan.load(sys.argv[1]), sys.argv[2]):
        print(p)


if __name__ == "__main__":  # pragma: no cover
    _main()
