r"""The Plan: the one artifact every stage reads or writes.

Planners produce a :class:`Plan`, the checks recompute everything from it with
Pinocchio and the surface, the optimiser consumes one and returns another, the viewers
show it, and JSON stores it.  Nothing downstream reaches back into a planner.

JSON schema (``schema`` = ``"stratopt.plan/1"``); T samples, F fingers, nq joints:

==================  ==============================  ==================================================
key                 type / shape                    meaning
==================  ==============================  ==================================================
schema              str                             ``"stratopt.plan/1"``
method              str                             ``"fitted-stratified"``, ``"semi-stratified"``,
                                                    ``"optimized"``, ...
times               (T,) float [s]                  sample times, strictly increasing
q                   (T, nq) float [rad]             joint angles, Pinocchio order (finger 1 first)
object_position     (T, 3) float                    object origin in the palm frame
object_rotation     (T, 3, 3) float                 palm-from-object rotation R_palm_object
surface             {"kind", "params"}              the object surface (:func:`surface_from_dict`)
in_contact          (T, F) bool                     finger i touches the object
fitted              (T, F, 3) float                 fitted coordinates (u, v, z) of every fingertip
                                                    (of its centre on the surface offset by
                                                    ``tip_radius``: (u, v) of the contact point,
                                                    z the gap; z = 0 in contact)
fingertips_palm     (T, F, 3) float                 fingertip positions in the palm frame
active_input        (T,) str                        the active fictitious input ("w_o1", "z_2",
                                                    "u_2", "v_2", "relocate_2", "" when none)
stratum             (T,) str                        "S_1234", "S_234", ...
segments            list of dict                    phases: {"index", "kind", "t_start", "t_end",
                                                    "stratum", "finger" (or null), "subsegment",
                                                    "active_input"}
hand_urdf           str                             the URDF text the plan was made for
fingertip_frames    (F,) str                        fingertip frame names in finger order
hand_name           str                             e.g. "paper", "allegro_right"
package_dirs        list of str                     where ``package://`` meshes resolve (may be empty)
task                dict                            what was asked (axis, angle_deg, ...), free form
solver              dict or null                    optimiser record (issue 6), else null
meta                dict                            free-form extra information (timings, versions)
tip_radius          float >= 0 (optional, 0.0)      fingertip sphere radius rho [length]: a fingertip
                                                    frame in contact is rho from the surface along
                                                    its normal (0: point contacts, the paper's hand)
==================  ==============================  ==================================================

Optional keys may be missing (older files load with their defaults).  ``task`` may
hold ``"check_options"``, the check thresholds the plan is meant to be judged by (e.g.
the Allegro hand's sigma_min threshold in metres); :func:`stratopt.checks.check_plan`
uses them for every option its caller leaves unset.

Floats are written with Python's shortest round-trip repr, so ``save`` then ``load``
is lossless.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from stratopt.errors import PlanFormatError
from stratopt.io import write_text_atomic

__all__ = ["Plan", "SCHEMA", "load_plan", "save_plan"]

SCHEMA = "stratopt.plan/1"

_ARRAY_FIELDS = {
    "times": (float, 1),
    "q": (float, 2),
    "object_position": (float, 2),
    "object_rotation": (float, 3),
    "in_contact": (bool, 2),
    "fitted": (float, 3),
    "fingertips_palm": (float, 3),
}


@dataclass
class Plan:
    """A sampled manipulation plan (see the module docstring for the schema).

    Array attributes are numpy arrays; ``active_input`` and ``stratum`` are lists of str.
    """

    method: str
    times: np.ndarray
    q: np.ndarray
    object_position: np.ndarray
    object_rotation: np.ndarray
    surface: dict
    in_contact: np.ndarray
    fitted: np.ndarray
    fingertips_palm: np.ndarray
    active_input: list
    stratum: list
    segments: list
    hand_urdf: str
    fingertip_frames: list
    hand_name: str = ""
    package_dirs: list = field(default_factory=list)
    task: dict = field(default_factory=dict)
    solver: dict | None = None
    meta: dict = field(default_factory=dict)
    tip_radius: float = 0.0

    def __post_init__(self) -> None:
        for name, (dtype, ndim) in _ARRAY_FIELDS.items():
            val = getattr(self, name)
            try:
                arr = np.asarray(val, dtype=dtype)
            except (TypeError, ValueError) as err:
                raise PlanFormatError(f"plan field {name!r} is not a numeric array") from err
            if arr.ndim != ndim:
                raise PlanFormatError(f"plan field {name!r} must have {ndim} dimensions, got shape {arr.shape}")
            setattr(self, name, arr)
        self.active_input = [str(a) for a in self.active_input]
        self.stratum = [str(s) for s in self.stratum]
        self.fingertip_frames = [str(s) for s in self.fingertip_frames]
        self.validate()

    # ------------------------------------------------------------ properties
    @property
    def n_samples(self) -> int:
        """T, the number of samples."""
        return int(self.times.shape[0])

    @property
    def n_fingers(self) -> int:
        """F, the number of fingers."""
        return len(self.fingertip_frames)

    @property
    def duration(self) -> float:
        """times[-1] - times[0] [s]."""
        return float(self.times[-1] - self.times[0]) if self.n_samples else 0.0

    def validate(self) -> None:
        """Check shapes and values; raise :class:`PlanFormatError` naming the first problem."""
        T, F = self.n_samples, self.n_fingers
        if T < 1:
            raise PlanFormatError("a plan needs at least one sample")
        if F < 1:
            raise PlanFormatError("a plan needs at least one fingertip frame")
        expect = {
            "q": (T, self.q.shape[1] if self.q.ndim == 2 else -1),
            "object_position": (T, 3),
            "object_rotation": (T, 3, 3),
            "in_contact": (T, F),
            "fitted": (T, F, 3),
            "fingertips_palm": (T, F, 3),
        }
        for name, shape in expect.items():
            if getattr(self, name).shape != shape:
                raise PlanFormatError(f"plan field {name!r} has shape {getattr(self, name).shape}; expected {shape}")
        for name in ("times", "q", "object_position", "object_rotation", "fitted", "fingertips_palm"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise PlanFormatError(f"plan field {name!r} contains non-finite values")
        if T > 1 and not np.all(np.diff(self.times) > 0):
            raise PlanFormatError("plan times must be strictly increasing")
        for name in ("active_input", "stratum"):
            if len(getattr(self, name)) != T:
                raise PlanFormatError(f"plan field {name!r} has {len(getattr(self, name))} entries; expected {T}")
        if not isinstance(self.surface, dict) or "kind" not in self.surface:
            raise PlanFormatError("plan field 'surface' must be an object with 'kind' and 'params'")
        if not isinstance(self.hand_urdf, str) or "<robot" not in self.hand_urdf:
            raise PlanFormatError("plan field 'hand_urdf' must hold the URDF text")
        if not isinstance(self.segments, list):
            raise PlanFormatError("plan field 'segments' must be a list")
        try:
            rho = float(self.tip_radius)
        except (TypeError, ValueError):
            rho = float("nan")
        if isinstance(self.tip_radius, bool) or not (np.isfinite(rho) and rho >= 0):
            raise PlanFormatError(f"plan field 'tip_radius' must be a finite number >= 0, got {self.tip_radius!r}")
        self.tip_radius = rho
        if not isinstance(self.task, dict):
            raise PlanFormatError("plan field 'task' must be an object")

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (arrays as nested lists)."""
        out: dict[str, Any] = {"schema": SCHEMA}
        for f in fields(self):
            val = getattr(self, f.name)
            out[f.name] = val.tolist() if isinstance(val, np.ndarray) else val
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Plan:
        """Inverse of :meth:`to_dict`; raises :class:`PlanFormatError` on a malformed dict."""
        if not isinstance(d, dict):
            raise PlanFormatError(f"a plan is a JSON object, got {type(d).__name__}")
        schema = d.get("schema")
        if schema != SCHEMA:
            raise PlanFormatError(f"unsupported plan schema {schema!r}; expected {SCHEMA!r}")
        names = [f.name for f in fields(cls)]
        required = [
            f.name for f in fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]
        missing = [k for k in required if k not in d]
        if missing:
            raise PlanFormatError(f"plan is missing the keys: {', '.join(missing)}")
        return cls(**{k: d[k] for k in names if k in d})

    def save(self, path: str | os.PathLike) -> Path:
        """Write JSON atomically (no half-written file on failure)."""
        return write_text_atomic(path, json.dumps(self.to_dict(), allow_nan=False) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> Plan:
        """Read a plan file; :class:`PlanFormatError` names what is wrong."""
        p = Path(path)
        if not p.is_file():
            raise PlanFormatError(f"plan file {str(p)!r} does not exist")
        try:
            d = json.loads(p.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise PlanFormatError(f"plan file {str(p)!r} is not valid JSON ({err})") from err
        return cls.from_dict(d)

    # ------------------------------------------------------------- helpers
    def with_(self, **changes) -> Plan:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    def hand(self):
        """The :class:`~stratopt.kinematics.hand.Hand` this plan was made for (from ``hand_urdf``)."""
        from stratopt.kinematics.hand import Hand

        return Hand.from_urdf_string(self.hand_urdf, self.fingertip_frames, name=self.hand_name,
                                     package_dirs=self.package_dirs)

    def surface_object(self):
        """The :class:`~hand_models.surfaces.Surface` of this plan."""
        from hand_models.surfaces import surface_from_dict

        return surface_from_dict(self.surface)

    def contact_intervals(self, finger: int) -> list[tuple[int, int]]:
        """Sample index ranges [start, end] (inclusive) during which ``finger`` (1-based) is in contact."""
        c = self.in_contact[:, finger - 1]
        out, start = [], None
        for k, flag in enumerate(c):
            if flag and start is None:
                start = k
            if not flag and start is not None:
                out.append((start, k - 1))
                start = None
        if start is not None:
            out.append((start, len(c) - 1))
        return out


def save_plan(plan: Plan, path: str | os.PathLike) -> Path:
    """Function form of :meth:`Plan.save`."""
    return plan.save(path)


def load_plan(path: str | os.PathLike) -> Plan:
    """Function form of :meth:`Plan.load`."""
    return Plan.load(path)

