"""Objects on the table and the sensor's pose relative to their edge.

An object is a closed contour given by its signed distance function (negative inside). The edge
pose of a point follows from it: the offset is the signed distance, and the edge's outward
normal is the distance's gradient. All geometry is written in jax.numpy, so the experiments can
jit and vmap it; it also takes plain floats.
"""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from palpate.registry import Registry
from palpate.types import Array, ArrayLike, Float, Scalar

__all__ = [
    "OBJECTS",
    "Circle",
    "Contour",
    "EdgePose",
    "Ellipse",
    "RoundedSquare",
    "object_named",
    "outline",
]


class EdgePose(NamedTuple):
    """The sensor's pose relative to the local edge of an object.

    Attributes:
        angle_deg: direction of the edge's outward normal in the table frame, in [0, 360). The
            sensor never rotates, so this is also the edge orientation seen by the sensor.
        offset_mm: signed distance of the sensor's centre from the edge along that normal:
            negative over the object, positive over air.
    """

    angle_deg: Float[ArrayLike, "*batch"]
    offset_mm: Float[ArrayLike, "*batch"]


class Contour(Protocol):
    """A closed, star-shaped object on the table around ``(centre_x_mm, centre_y_mm)``."""

    centre_x_mm: float
    centre_y_mm: float

    def signed_distance(self, x_mm: Scalar, y_mm: Scalar) -> Float[Array, ""]:
        """Distance to the edge, negative inside the object."""
        ...

    def edge_pose(self, x_mm: Scalar, y_mm: Scalar) -> EdgePose: ...

    def boundary(self, fraction: Scalar) -> tuple[Float[Array, ""], Float[Array, ""]]:
        """The edge point ``(x, y)`` at polar angle ``360 * fraction`` deg from the centre."""
        ...

    @property
    def perimeter_mm(self) -> float: ...


@partial(jax.jit, static_argnums=0)
def _edge_pose(contour, x_mm, y_mm) -> EdgePose:
    gx, gy = jax.grad(contour.signed_distance, argnums=(0, 1))(
        jnp.asarray(x_mm, jnp.float32), jnp.asarray(y_mm, jnp.float32)
    )
    angle_deg = jnp.degrees(jnp.arctan2(gy, gx)) % 360.0
    return EdgePose(angle_deg, contour.signed_distance(x_mm, y_mm))


@partial(jax.jit, static_argnums=0)
def _boundary(contour, fraction):
    """Bisection along the ray from the centre (the objects are star-shaped)."""
    a = 2.0 * jnp.pi * jnp.asarray(fraction, jnp.float32)
    centre = jnp.asarray([contour.centre_x_mm, contour.centre_y_mm])
    direction = jnp.stack([jnp.cos(a), jnp.sin(a)])

    def bisect(_, bounds):
        low, high = bounds
        mid = 0.5 * (low + high)
        x, y = centre + mid * direction
        inside = contour.signed_distance(x, y) < 0
        return jnp.where(inside, mid, low), jnp.where(inside, high, mid)

    low, _ = jax.lax.fori_loop(0, 40, bisect, (0.0, 4.0 * contour.perimeter_mm / jnp.pi))
    return tuple(centre + low * direction)


def outline(contour: Contour, n_points: int = 181) -> np.ndarray:
    """``n_points`` edge points of ``contour`` evenly spaced in polar angle, the first and the
    last the same: ``[n_points, 2]`` mm, to draw the object with (one vmapped call)."""
    x, y = jax.vmap(contour.boundary)(jnp.linspace(0.0, 1.0, n_points))
    return np.stack([np.asarray(x), np.asarray(y)], axis=-1)


class _SignedDistanceContour:
    """Edge poses and boundary points from a subclass's ``signed_distance``."""

    def edge_pose(self, x_mm, y_mm) -> EdgePose:
        """The edge pose of a point: the distance's gradient is the outward normal."""
        return _edge_pose(self, x_mm, y_mm)

    def boundary(self, fraction):
        """The edge point at polar angle ``360 * fraction`` deg from the centre, ``(x, y)``."""
        return _boundary(self, fraction)


class Circle(NamedTuple):
    """A disc on the table, the paper's stimulus."""

    centre_x_mm: float = 325.0
    centre_y_mm: float = 150.0
    radius_mm: float = 40.0

    def signed_distance(self, x_mm, y_mm):
        return jnp.hypot(x_mm - self.centre_x_mm, y_mm - self.centre_y_mm) - self.radius_mm

    edge_pose = _SignedDistanceContour.edge_pose
    boundary = _SignedDistanceContour.boundary

    @property
    def perimeter_mm(self) -> float:
        return 2.0 * math.pi * self.radius_mm

    def point(self, angle_deg: float, offset_mm: float) -> tuple[float, float]:
        """Table coordinates of the point at ``offset_mm`` past the edge along ``angle_deg``."""
        r = self.radius_mm + offset_mm
        a = math.radians(angle_deg)
        return self.centre_x_mm + r * math.cos(a), self.centre_y_mm + r * math.sin(a)


class Ellipse(NamedTuple):
    """An ellipse with semi-axes ``a_mm`` (along x) and ``b_mm``: curvature changes smoothly."""

    centre_x_mm: float = 325.0
    centre_y_mm: float = 150.0
    a_mm: float = 55.0
    b_mm: float = 30.0

    def _nearest(self, x_mm, y_mm):
        """Parameter ``t`` of the nearest point ``(a cos t, b sin t)`` in the first quadrant of
        ``(|x|, |y|)`` (Newton's method from the polar estimate; exact within the band, away
        from the evolute near the centre), and the signed distance."""
        px = jnp.abs(jnp.asarray(x_mm, jnp.float32) - self.centre_x_mm)
        py = jnp.abs(jnp.asarray(y_mm, jnp.float32) - self.centre_y_mm)
        a, b = self.a_mm, self.b_mm

        def newton(_, t):
            c, s = jnp.cos(t), jnp.sin(t)
            # derivative of |p - e(t)|^2 / 2 and its derivative
            f = (b * b - a * a) * c * s + px * a * s - py * b * c
            df = (b * b - a * a) * (c * c - s * s) + px * a * c + py * b * s
            return jnp.clip(t - f / df, 0.0, jnp.pi / 2)

        t = jax.lax.fori_loop(0, 8, newton, jnp.arctan2(a * py, b * px))
        distance = jnp.hypot(px - a * jnp.cos(t), py - b * jnp.sin(t))
        inside = (px / a) ** 2 + (py / b) ** 2 < 1.0
        return t, jnp.where(inside, -distance, distance)

    def signed_distance(self, x_mm, y_mm):
        return self._nearest(x_mm, y_mm)[1]

    def edge_pose(self, x_mm, y_mm) -> EdgePose:
        """The normal of the nearest point, in closed form: near the edge the distance's
        gradient is ill-conditioned."""
        return _ellipse_pose(self, x_mm, y_mm)

    boundary = _SignedDistanceContour.boundary

    @property
    def perimeter_mm(self) -> float:
        a, b = self.a_mm, self.b_mm  # Ramanujan's approximation
        return math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))


@partial(jax.jit, static_argnums=0)
def _ellipse_pose(ellipse: Ellipse, x_mm, y_mm) -> EdgePose:
    t, offset = ellipse._nearest(x_mm, y_mm)
    sx = jnp.where(jnp.asarray(x_mm) < ellipse.centre_x_mm, -1.0, 1.0)
    sy = jnp.where(jnp.asarray(y_mm) < ellipse.centre_y_mm, -1.0, 1.0)
    normal = jnp.arctan2(sy * jnp.sin(t) / ellipse.b_mm, sx * jnp.cos(t) / ellipse.a_mm)
    return EdgePose(jnp.degrees(normal) % 360.0, offset)


class RoundedSquare(NamedTuple):
    """A square of side ``2 * half_side_mm`` with corners rounded to ``corner_mm``: straight
    edges and sharp turns."""

    centre_x_mm: float = 325.0
    centre_y_mm: float = 150.0
    half_side_mm: float = 35.0
    corner_mm: float = 8.0

    def signed_distance(self, x_mm, y_mm):
        q = jnp.stack([jnp.abs(x_mm - self.centre_x_mm), jnp.abs(y_mm - self.centre_y_mm)])
        q = q - (self.half_side_mm - self.corner_mm)
        outside = jnp.hypot(jnp.maximum(q[0], 0.0), jnp.maximum(q[1], 0.0))
        return outside + jnp.minimum(jnp.maximum(q[0], q[1]), 0.0) - self.corner_mm

    edge_pose = _SignedDistanceContour.edge_pose
    boundary = _SignedDistanceContour.boundary

    @property
    def perimeter_mm(self) -> float:
        straight = 2.0 * (self.half_side_mm - self.corner_mm)
        return 4.0 * straight + 2.0 * math.pi * self.corner_mm


OBJECTS = Registry(
    "object", {"circle": Circle, "ellipse": Ellipse, "rounded-square": RoundedSquare}
)


def object_named(name: str) -> Contour:
    """An object with default dimensions by name: one of `OBJECTS`."""
    return OBJECTS.make(name)
