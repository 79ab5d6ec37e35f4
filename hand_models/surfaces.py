r"""Parametric object surfaces: the egg of eq. (1) of [HLP]_, a sphere, an ellipsoid, and
the offset of any of them (the surface a fingertip sphere's centre moves on).

Every surface is a map :math:`c(u, v)` from the parameter domain
:math:`u \in (-\pi/2, \pi/2)` (latitude-like), :math:`v \in (-\pi, \pi]` (longitude,
periodic) to points in the **object frame** [length units of the model; the paper's
hand has unit links].  The formula is written once as a CasADi expression; every
derivative (c_u, c_v, the normal and its derivatives) is exact symbolic
differentiation of it.

Conventions
-----------
* The *outward* unit normal is :math:`n = s\,(c_u \times c_v)/\lVert c_u \times c_v\rVert`
  with an orientation sign :math:`s` fixed per surface.  For all three surfaces here
  (and for the egg as printed in eq. (1)) :math:`c_u \times c_v` points **into** the
  object, so :math:`s = -1`.  A test checks the sign against the inside test.
* The fitted coordinate ``z`` (section 5) is measured along the outward normal: the
  point with fitted coordinates ``(u, v, z)`` is :math:`c(u,v) + z\, n(u,v)`.
* At the poles :math:`u = \pm\pi/2` the parametrization is singular (c_v = 0, the
  longitude is undefined): every evaluation that needs the normal raises
  :class:`~stratopt.errors.SurfaceSingularityError` there instead of returning NaN.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError, ProjectionError, SurfaceSingularityError

__all__ = [
    "Surface",
    "Egg",
    "Sphere",
    "Ellipsoid",
    "OffsetSurface",
    "Mesh",
    "surface_from_dict",
    "POLE_TOLERANCE",
]

#: distance in u [rad] from +-pi/2 below which the parametrization counts as singular.
POLE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in the object frame.

    Attributes
    ----------
    vertices : ndarray, shape (V, 3)
    faces : ndarray of int, shape (F, 3)
        Counter-clockwise seen from outside (right-hand normals point outward).
    """

    vertices: np.ndarray
    faces: np.ndarray

    def face_normals(self) -> np.ndarray:
        """Unit normals of the faces, shape (F, 3)."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        n = np.cross(b - a, c - a)
        return n / np.linalg.norm(n, axis=1, keepdims=True)


def _wrap_angle(v: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]."""
    w = np.mod(np.asarray(v, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


class Surface(ABC):
    """A closed parametric surface :math:`c(u, v)` in its object frame.

    Subclasses give :meth:`_point_expr` (the formula) and :meth:`implicit_value`
    (a function that is negative inside, zero on and positive outside the surface).
    """

    #: orientation sign s of n = s (c_u x c_v)/|c_u x c_v| making n outward.
    normal_sign: float = -1.0
    kind: str = "surface"

    def __init__(self) -> None:
        u, v, z = ca.SX.sym("u"), ca.SX.sym("v"), ca.SX.sym("z")
        c = self._point_expr(u, v)
        cu, cv = ca.jacobian(c, u), ca.jacobian(c, v)
        cross = ca.cross(cu, cv)
        area = ca.norm_2(cross)
        n = self.normal_sign * cross / area
        offset = c + z * n
        uvz = ca.vertcat(u, v, z)
        self._f_point = ca.Function("c", [u, v], [c])
        self._f_partials = ca.Function("c_uv", [u, v], [cu, cv])
        self._f_frame = ca.Function("frame", [u, v], [c, cu, cv, n, area])
        self._f_offset = ca.Function("offset", [uvz], [offset, ca.jacobian(offset, uvz)])
        # symbolic handles for users who want to build on the expressions
        self.sym_u, self.sym_v, self.sym_z = u, v, z
        self.sym_point = c
        self.sym_normal = n
        self._maps: dict[str, ca.Function] = {}

    # ---------------------------------------------------------------- formula
    @abstractmethod
    def _point_expr(self, u: ca.SX, v: ca.SX) -> ca.SX:
        """c(u, v) as a CasADi SX column (3, 1)."""

    @abstractmethod
    def implicit_value(self, p: np.ndarray) -> np.ndarray:
        """Implicit function F(p), negative inside; ``p`` (..., 3) in the object frame."""

    def implicit_expr(self, p, smooth: bool = False):
        r"""The implicit function as a CasADi expression of an object-frame point ``p`` (3, 1).

        ``smooth=False`` is :meth:`implicit_value` itself (same value everywhere, for
        evaluation); ``smooth=True`` is a C^1 function with the same sign and the same
        zero set, for use inside an NLP (no ``sqrt`` of zero, no ``asin`` at +-1).  See
        each surface for the formula.

        Parameters
        ----------
        p : casadi.SX or casadi.MX, shape (3, 1)
            Point in the object frame [length].
        smooth : bool
            Return the smooth surrogate instead of the exact implicit function.
        """
        raise NotImplementedError(f"{type(self).__name__} has no CasADi implicit function")

    @abstractmethod
    def params(self) -> dict[str, float]:
        """The parameters that define this surface (for JSON)."""

    @property
    @abstractmethod
    def bounding_radius(self) -> float:
        """Radius of a ball about the object origin that contains the surface."""

    # ------------------------------------------------------------- utilities
    def to_dict(self) -> dict[str, Any]:
        """``{"kind": ..., "params": {...}}``, the inverse of :func:`surface_from_dict`."""
        return {"kind": self.kind, "params": self.params()}

    def __repr__(self) -> str:
        ps = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({ps})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Surface) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash((self.kind, tuple(sorted(self.params().items()))))

    @property
    def domain(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Parameter domain ((u_min, u_max), (v_min, v_max)); u open at the poles, v periodic."""
        return ((-math.pi / 2, math.pi / 2), (-math.pi, math.pi))

    def _mapped(self, name: str, n: int) -> ca.Function:
        key = f"{name}:{n}"
        if key not in self._maps:
            base = {
                "point": self._f_point,
                "partials": self._f_partials,
                "frame": self._f_frame,
                "offset": self._f_offset,
            }[name]
            self._maps[key] = base.map(n)
        return self._maps[key]

    @staticmethod
    def _uv_arrays(u, v) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        try:
            u, v = np.broadcast_arrays(u, v)
        except ValueError as err:
            raise InvalidInputError(f"u and v have incompatible shapes {u.shape} and {v.shape}") from err
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
            raise InvalidInputError("surface parameters u, v must be finite")
        return u.reshape(-1), v.reshape(-1), u.shape

    def _check_poles(self, u: np.ndarray) -> None:
        bad = np.abs(u) > math.pi / 2 - POLE_TOLERANCE
        if np.any(bad):
            worst = float(u[bad][0])
            raise SurfaceSingularityError(
                f"u = {worst:.9f} is at or beyond a pole of the {self.kind} "
                f"(allowed: |u| < pi/2 - {POLE_TOLERANCE:g}); the normal and the fitted "
                "coordinates (u, v, z) are undefined there"
            )

    # ------------------------------------------------------------ evaluation
    def point(self, u, v) -> np.ndarray:
        """c(u, v), eq. (1) for the egg. Shape (..., 3) for u, v of shape (...)."""
        uf, vf, shape = self._uv_arrays(u, v)
        out = np.array(self._mapped("point", uf.size)(uf, vf), dtype=float).T
        return out.reshape(*shape, 3)

    def frame(self, u, v) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(c, c_u, c_v, n): point, partial derivatives and outward unit normal, each (..., 3).

        Raises
        ------
        SurfaceSingularityError
            At (or within :data:`POLE_TOLERANCE` of) a pole.
        """
        uf, vf, shape = self._uv_arrays(u, v)
        self._check_poles(uf)
        c, cu, cv, n, area = (np.array(a, dtype=float) for a in self._mapped("frame", uf.size)(uf, vf))
        if np.any(area < 1e-12):
            raise SurfaceSingularityError(f"the {self.kind} parametrization is singular (|c_u x c_v| ~ 0)")
        return tuple(a.T.reshape(*shape, 3) for a in (c, cu, cv, n))  # type: ignore[return-value]

    def partials(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """(c_u, c_v), each of shape (..., 3); defined at the poles too."""
        uf, vf, shape = self._uv_arrays(u, v)
        cu, cv = (np.array(a, dtype=float).T.reshape(*shape, 3) for a in self._mapped("partials", uf.size)(uf, vf))
        return cu, cv

    def normal(self, u, v) -> np.ndarray:
        """Outward unit normal n(u, v), shape (..., 3)."""
        return self.frame(u, v)[3]

    def offset_point(self, uvz) -> np.ndarray:
        r"""Object-frame point with fitted coordinates: :math:`c(u,v) + z\,n(u,v)`, shape (..., 3)."""
        uvz = self._uvz_array(uvz)
        flat = uvz.reshape(-1, 3)
        self._check_poles(flat[:, 0])
        out = np.array(self._mapped("offset", flat.shape[0])(flat.T)[0], dtype=float).T
        return out.reshape(uvz.shape)

    def offset_jacobian(self, uvz) -> np.ndarray:
        r""":math:`\partial (c + z n) / \partial (u, v, z)`, shape (..., 3, 3) (columns u, v, z)."""
        uvz = self._uvz_array(uvz)
        flat = uvz.reshape(-1, 3)
        self._check_poles(flat[:, 0])
        jac = np.array(self._mapped("offset", flat.shape[0])(flat.T)[1], dtype=float)  # (3, 3N)
        jac = jac.reshape(3, flat.shape[0], 3).transpose(1, 0, 2)
        return jac.reshape(*uvz.shape[:-1], 3, 3)

    @staticmethod
    def _uvz_array(uvz) -> np.ndarray:
        a = np.asarray(uvz, dtype=float)
        if a.shape[-1:] != (3,):
            raise InvalidInputError(f"fitted coordinates must have a last axis of size 3 (u, v, z); got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InvalidInputError("fitted coordinates (u, v, z) must be finite")
        return a

    # ------------------------------------------------------- inside / distance
    def is_inside(self, p) -> np.ndarray:
        """True where the object-frame point(s) ``p`` (..., 3) lie strictly inside."""
        return np.asarray(self.implicit_value(np.asarray(p, dtype=float))) < 0.0

    def project(self, p, guess=None, *, tol: float = 1e-13, max_iter: int = 60) -> np.ndarray:
        r"""Fitted coordinates (u, v, z) of object-frame point(s) ``p``: the inverse of :meth:`offset_point`.

        Solves :math:`c(u,v) + z\,n(u,v) = p` by Newton's method (projection of ``p``
        onto the surface along the normal, section 5 and Fig. 5 of [HLP]_).  Without a
        ``guess``, the start is the nearest vertex of a parameter grid, so the result
        is the foot of the normal through ``p`` that lies closest to ``p``.

        Parameters
        ----------
        p : array_like, shape (..., 3)
            Points in the object frame.
        guess : array_like, shape (..., 3), optional
            Starting fitted coordinates (e.g. from the previous sample of a trajectory).

        Returns
        -------
        ndarray, shape (..., 3)
            (u, v, z) with v wrapped to (-pi, pi].

        Raises
        ------
        SurfaceSingularityError
            If the foot of the normal is at a pole (|u| >= pi/2 - POLE_TOLERANCE).
        ProjectionError
            If Newton's method does not converge.
        """
        p = np.asarray(p, dtype=float)
        if p.shape[-1:] != (3,) or not np.all(np.isfinite(p)):
            raise InvalidInputError(f"points must be finite with a last axis of size 3; got shape {p.shape}")
        flat = p.reshape(-1, 3)
        if guess is None:
            x = self._grid_guess(flat)
        else:
            x = np.array(np.broadcast_to(np.asarray(guess, dtype=float), p.shape).reshape(-1, 3))
        for k in range(flat.shape[0]):
            x[k] = self._newton(flat[k], x[k], tol=tol, max_iter=max_iter)
        x[:, 1] = _wrap_angle(x[:, 1])
        return x.reshape(p.shape)

    def _newton(self, p: np.ndarray, x: np.ndarray, *, tol: float, max_iter: int) -> np.ndarray:
        lim = math.pi / 2 - POLE_TOLERANCE
        scale = max(1.0, float(np.linalg.norm(p)))
        for _ in range(max_iter):
            if abs(x[0]) > lim:
                self._check_poles(np.array([x[0]]))
            f, jac = self._f_offset(x)
            r = np.array(f, dtype=float).reshape(3) - p
            if np.linalg.norm(r) <= tol * scale:
                return x
            jac = np.array(jac, dtype=float)
            try:
                step = np.linalg.solve(jac, -r)
            except np.linalg.LinAlgError as err:  # a focal point of the normal map
                raise ProjectionError(f"normal projection is singular at (u, v, z) = {x}") from err
            # damp steps that would jump across a pole or far along the surface
            t = 1.0
            if abs(step[0]) > 0.5 or abs(step[1]) > 1.0:
                t = min(0.5 / max(abs(step[0]), 1e-300), 1.0 / max(abs(step[1]), 1e-300), 1.0)
            while abs(x[0] + t * step[0]) > lim and t > 1e-6:
                t *= 0.5
            x = x + t * step
        f, _ = self._f_offset(x)
        res = float(np.linalg.norm(np.array(f, dtype=float).reshape(3) - p))
        if res <= 1e3 * tol * scale:
            return x
        raise ProjectionError(
            f"projection of {p} onto the {self.kind} did not converge in {max_iter} Newton steps "
            f"(residual {res:.2e})"
        )

    def _grid_guess(self, pts: np.ndarray, n_u: int = 41, n_v: int = 80) -> np.ndarray:
        if not hasattr(self, "_grid"):
            lim = math.pi / 2 - 0.02
            uu, vv = np.meshgrid(np.linspace(-lim, lim, n_u), np.linspace(-math.pi, math.pi, n_v, endpoint=False))
            self._grid = (uu.reshape(-1), vv.reshape(-1), self.point(uu.reshape(-1), vv.reshape(-1)))
        gu, gv, gp = self._grid
        d2 = ((pts[:, None, :] - gp[None, :, :]) ** 2).sum(axis=2)
        k = np.argmin(d2, axis=1)
        x = np.zeros((pts.shape[0], 3))
        x[:, 0], x[:, 1] = gu[k], gv[k]
        n = self.normal(x[:, 0], x[:, 1])
        x[:, 2] = np.einsum("ij,ij->i", pts - gp[k], n)
        return x

    def signed_distance(self, p) -> np.ndarray:
        """Signed distance along the normal of the nearest normal foot (negative inside), shape (...)."""
        return self.project(p)[..., 2]

    # ------------------------------------------------------------------ mesh
    def mesh(self, n_u: int = 32, n_v: int = 64) -> Mesh:
        """A closed triangle mesh: ``n_u`` latitude intervals (poles as single vertices), ``n_v`` longitudes."""
        if n_u < 2 or n_v < 3:
            raise InvalidInputError(f"mesh needs n_u >= 2 and n_v >= 3, got {n_u}, {n_v}")
        us = np.linspace(-math.pi / 2, math.pi / 2, n_u + 1)[1:-1]
        vs = np.linspace(-math.pi, math.pi, n_v, endpoint=False)
        uu, vv = np.meshgrid(us, vs, indexing="ij")
        ring = self.point(uu, vv).reshape(-1, 3)
        south = self.point(-math.pi / 2, 0.0).reshape(1, 3)
        north = self.point(math.pi / 2, 0.0).reshape(1, 3)
        verts = np.vstack([ring, south, north])
        s_idx, n_idx = ring.shape[0], ring.shape[0] + 1
        faces = []
        idx = lambda i, j: i * n_v + (j % n_v)  # noqa: E731
        for i in range(len(us) - 1):
            for j in range(n_v):
                a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
                faces += [(a, b, c), (a, c, d)]
        for j in range(n_v):
            faces.append((s_idx, idx(0, j + 1), idx(0, j)))
            last = len(us) - 1
            faces.append((n_idx, idx(last, j), idx(last, j + 1)))
        faces = np.asarray(faces, dtype=np.int64)
        mesh = Mesh(verts, faces)
        # orient outward whatever the parametrization's handedness
        centroid = verts[faces].mean(axis=1)
        if np.mean(np.einsum("ij,ij->i", mesh.face_normals(), centroid)) < 0:
            mesh = Mesh(verts, faces[:, [0, 2, 1]].copy())
        return mesh


def _surface_of_revolution_implicit(p: np.ndarray, height: float, radius_of_u) -> np.ndarray:
    """F = r - rho(u(z)) for c = (rho(u) cos v, rho(u) sin v, height sin u); |z| > height is outside."""
    p = np.asarray(p, dtype=float)
    r = np.hypot(p[..., 0], p[..., 1])
    s = p[..., 2] / height
    inside_band = np.abs(s) < 1.0
    u = np.arcsin(np.clip(s, -1.0, 1.0))
    f = r - radius_of_u(u)
    # outside the z-band: positive, growing with the distance to the band
    return np.where(inside_band, f, np.maximum(f, 0.0) + (np.abs(s) - 1.0) * height + 1e-300)


class Egg(Surface):
    r"""The egg of eq. (1) of [HLP]_ (after Goodwine 1999):

    .. math:: c(u, v) = \big((1 + u/\pi)\cos u \cos v,\ (1 + u/\pi)\cos u \sin v,\ \tfrac{\pi}{2}\sin u\big).

    Its radius in the plane z = 0 is 1, its semi-axis along z is pi/2, and it is wider
    at the top (u > 0) than at the bottom.  :math:`c_u \times c_v` points into the egg.
    """

    kind = "egg"

    def _point_expr(self, u, v):
        rho = (1 + u / ca.pi) * ca.cos(u)
        return ca.vertcat(rho * ca.cos(v), rho * ca.sin(v), ca.pi / 2 * ca.sin(u))

    def implicit_value(self, p):
        return _surface_of_revolution_implicit(p, math.pi / 2, lambda u: (1 + u / math.pi) * np.cos(u))

    def implicit_expr(self, p, smooth: bool = False):
        r"""CasADi form of the egg's implicit function (see :meth:`Surface.implicit_expr`).

        With :math:`s = 2 z/\pi` and :math:`\rho(u) = (1 + u/\pi)\cos u`:

        * ``smooth=False``: :math:`r - \rho(\arcsin s)` for :math:`|s| < 1` and
          :math:`\max(r - \rho, 0) + (|s| - 1)\pi/2` beyond, exactly
          :meth:`implicit_value`.  Its gradient is unbounded on the z axis (r = 0) and at
          the poles (:math:`\arcsin'(\pm 1) = \infty`): evaluate it, do not
          differentiate it there.
        * ``smooth=True``: :math:`G/2` with
          :math:`G = x^2 + y^2 - (1 + \arcsin(\bar s)/\pi)^2 (1 - s^2)`, where
          :math:`\bar s` is s clipped to :math:`\pm(1 - 10^{-9})`.  Since
          :math:`\rho(\arcsin s)^2 = (1 + \arcsin(s)/\pi)^2 (1 - s^2)`, G has the
          sign of :math:`r - \rho` (it is :math:`(r - \rho)(r + \rho)`) and the same
          zero set; it is C^1 everywhere (:math:`\partial G/\partial s \to 9/2` from
          both sides at :math:`s = 1`) and beyond the poles
          :math:`G = r^2 + (1 \pm 1/2)^2 (s^2 - 1) > 0`.  Near the equator
          (:math:`\rho \approx 1`) G/2 is first-order equal to :math:`r - \rho`.
        """
        h = math.pi / 2
        s = p[2] / h
        if smooth:
            lim = 1.0 - 1e-9
            a = ca.asin(ca.fmin(ca.fmax(s, -lim), lim))
            return 0.5 * (p[0] ** 2 + p[1] ** 2 - (1 + a / ca.pi) ** 2 * (1 - s**2))
        r = ca.sqrt(p[0] ** 2 + p[1] ** 2)
        u = ca.asin(ca.fmin(ca.fmax(s, -1.0), 1.0))
        f = r - (1 + u / ca.pi) * ca.cos(u)
        return ca.if_else(ca.fabs(s) < 1.0, f, ca.fmax(f, 0.0) + (ca.fabs(s) - 1.0) * h + 1e-300)

    def params(self):
        return {}

    @property
    def bounding_radius(self) -> float:
        return math.pi / 2


class Sphere(Surface):
    r"""Sphere of radius ``radius``: :math:`c = r(\cos u \cos v, \cos u \sin v, \sin u)`."""

    kind = "sphere"

    def __init__(self, radius: float = 1.0):
        radius = float(radius)
        if not (math.isfinite(radius) and radius > 0):
            raise InvalidInputError(f"sphere radius must be finite and > 0, got {radius}")
        self.radius = radius
        super().__init__()

    def _point_expr(self, u, v):
        r = self.radius
        return ca.vertcat(r * ca.cos(u) * ca.cos(v), r * ca.cos(u) * ca.sin(v), r * ca.sin(u))

    def implicit_value(self, p):
        return np.linalg.norm(np.asarray(p, dtype=float), axis=-1) - self.radius

    def implicit_expr(self, p, smooth: bool = False):
        r"""CasADi form: :math:`\lVert p\rVert - r`; ``smooth=True``: :math:`(\lVert p\rVert^2 - r^2)/(2r)`
        (same sign and zero set, first-order equal on the sphere, smooth at p = 0)."""
        if smooth:
            return (ca.dot(p, p) - self.radius**2) / (2 * self.radius)
        return ca.norm_2(p) - self.radius

    def params(self):
        return {"radius": self.radius}

    @property
    def bounding_radius(self) -> float:
        return self.radius


class Ellipsoid(Surface):
    r"""Ellipsoid with semi-axes a, b, c: :math:`(a\cos u\cos v,\ b\cos u\sin v,\ c\sin u)`."""

    kind = "ellipsoid"

    def __init__(self, a: float = 1.0, b: float = 1.0, c: float = 1.0):
        vals = [float(a), float(b), float(c)]
        if not all(math.isfinite(x) and x > 0 for x in vals):
            raise InvalidInputError(f"ellipsoid semi-axes must be finite and > 0, got {vals}")
        self.a, self.b, self.c = vals
        super().__init__()

    def _point_expr(self, u, v):
        return ca.vertcat(self.a * ca.cos(u) * ca.cos(v), self.b * ca.cos(u) * ca.sin(v), self.c * ca.sin(u))

    def implicit_value(self, p):
        p = np.asarray(p, dtype=float)
        q = (p[..., 0] / self.a) ** 2 + (p[..., 1] / self.b) ** 2 + (p[..., 2] / self.c) ** 2
        return (np.sqrt(q) - 1.0) * min(self.a, self.b, self.c)

    def implicit_expr(self, p, smooth: bool = False):
        r"""CasADi form: :math:`(\sqrt{Q} - 1)\min(a, b, c)` with
        :math:`Q = (x/a)^2 + (y/b)^2 + (z/c)^2`; ``smooth=True``: :math:`(Q - 1)\min(a, b, c)/2`
        (same sign and zero set, first-order equal on the surface, smooth at p = 0)."""
        q = (p[0] / self.a) ** 2 + (p[1] / self.b) ** 2 + (p[2] / self.c) ** 2
        m = min(self.a, self.b, self.c)
        if smooth:
            return 0.5 * (q - 1.0) * m
        return (ca.sqrt(q) - 1.0) * m

    def params(self):
        return {"a": self.a, "b": self.b, "c": self.c}

    @property
    def bounding_radius(self) -> float:
        return max(self.a, self.b, self.c)


class OffsetSurface(Surface):
    r"""The surface at distance ``offset`` outside ``base``: :math:`c_\rho(u, v) = c(u, v) + \rho\, n(u, v)`.

    The locus of the centre of a sphere of radius :math:`\rho` rolling on the outside
    of ``base`` (a fingertip sphere touching the object, issue 8).  Same parameters
    (u, v) as the base and the same outward normal (for a convex base and
    :math:`\rho \ge 0`, :math:`\partial_u c_\rho \times \partial_v c_\rho` is a positive
    multiple of :math:`c_u \times c_v`), so a point with fitted coordinates
    (u, v, z) on the offset surface is :math:`c + (\rho + z)\,n` of the base: z is the
    gap between the sphere and the base, z = 0 means touching at :math:`c(u, v)`.
    The formula is the base's CasADi expression plus :math:`\rho` times its exact
    symbolic normal, so every derivative stays exact.

    Parameters
    ----------
    base : Surface
        The physical surface (object frame).
    offset : float
        :math:`\rho \ge 0` [length].
    """

    kind = "offset"

    def __init__(self, base: Surface, offset: float):
        if isinstance(base, dict):
            base = surface_from_dict(base)
        if not isinstance(base, Surface):
            raise InvalidInputError(f"the base of an offset surface must be a Surface, got {type(base).__name__}")
        offset = float(offset)
        if not (math.isfinite(offset) and offset >= 0):
            raise InvalidInputError(f"surface offset must be finite and >= 0, got {offset}")
        self.base = base
        self.offset = offset
        self.normal_sign = base.normal_sign
        super().__init__()

    def _point_expr(self, u, v):
        c = self.base._point_expr(u, v)
        cross = ca.cross(ca.jacobian(c, u), ca.jacobian(c, v))
        return c + self.offset * self.base.normal_sign * cross / ca.norm_2(cross)

    def implicit_value(self, p):
        r"""Signed distance to the base minus :math:`\rho` (negative inside), shape (...).

        Closed form for a sphere base (:math:`\lVert p\rVert - r - \rho`); otherwise
        the fitted z of :meth:`Surface.project` on this surface (Newton along the
        normal from a grid start, per point)."""
        p = np.asarray(p, dtype=float)
        if isinstance(self.base, Sphere):
            return np.linalg.norm(p, axis=-1) - (self.base.radius + self.offset)
        return self.project(p)[..., 2]

    def implicit_expr(self, p, smooth: bool = False):
        r"""CasADi form, for a sphere base only: :math:`\lVert p\rVert - (r + \rho)`;
        ``smooth=True``: :math:`(\lVert p\rVert^2 - R^2)/(2R)`, :math:`R = r + \rho`."""
        if not isinstance(self.base, Sphere):
            raise NotImplementedError(f"no CasADi implicit function for an offset {self.base.kind}")
        R = self.base.radius + self.offset
        if smooth:
            return (ca.dot(p, p) - R**2) / (2 * R)
        return ca.norm_2(p) - R

    def params(self):
        return {"base": self.base.to_dict(), "offset": self.offset}

    def __hash__(self) -> int:
        return hash((self.kind, hash(self.base), self.offset))

    @property
    def bounding_radius(self) -> float:
        return self.base.bounding_radius + self.offset


_KINDS = {"egg": Egg, "sphere": Sphere, "ellipsoid": Ellipsoid, "offset": OffsetSurface}


def surface_from_dict(d: dict[str, Any]) -> Surface:
    """Rebuild a surface from :meth:`Surface.to_dict` output."""
    if not isinstance(d, dict) or "kind" not in d:
        raise InvalidInputError(f"a surface is a dict with 'kind' and 'params'; got {d!r}")
    kind = d["kind"]
    if kind not in _KINDS:
        raise InvalidInputError(f"unknown surface kind {kind!r}; allowed: {', '.join(_KINDS)}")
    params = d.get("params", {}) or {}
    try:
        return _KINDS[kind](**params)
    except TypeError as err:
        raise InvalidInputError(f"bad parameters {params!r} for surface kind {kind!r}") from err
