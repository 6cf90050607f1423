"""Objects on the table and the sensor's pose relative to their edge."""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

__all__ = ["Circle", "Contour", "EdgePose"]


class EdgePose(NamedTuple):
    """The sensor's pose relative to the local edge of an object.

    Attributes:
        angle_deg: direction of the edge's outward normal in the table frame, in [0, 360). The
            sensor never rotates, so this is also the edge orientation seen by the sensor.
        offset_mm: signed distance of the sensor's centre from the edge along that normal:
            negative over the object, positive over air.
    """

    angle_deg: float
    offset_mm: float


class Contour(Protocol):
    """A closed object on the table: anything that tells the edge pose of a point."""

    def edge_pose(self, x_mm: float, y_mm: float) -> EdgePose: ...


class Circle(NamedTuple):
    """A disc on the table, the paper's stimulus."""

    centre_x_mm: float = 325.0
    centre_y_mm: float = 150.0
    radius_mm: float = 40.0

    def edge_pose(self, x_mm: float, y_mm: float) -> EdgePose:
        dx, dy = x_mm - self.centre_x_mm, y_mm - self.centre_y_mm
        angle_deg = math.degrees(math.atan2(dy, dx)) % 360.0
        return EdgePose(angle_deg, math.hypot(dx, dy) - self.radius_mm)

    def point(self, angle_deg: float, offset_mm: float) -> tuple[float, float]:
        """Table coordinates of the point at ``offset_mm`` past the edge along ``angle_deg``."""
        r = self.radius_mm + offset_mm
        a = math.radians(angle_deg)
        return self.centre_x_mm + r * math.cos(a), self.centre_y_mm + r * math.sin(a)
