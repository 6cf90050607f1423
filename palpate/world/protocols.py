"""The roles a rig plays: a `Sensor` that taps and a `Platform` that moves it.

The simulated rig and the real rig implement the same protocols, so data collection, the live
loop and the experiments run unchanged on either.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from palpate.world.objects import EdgePose

__all__ = ["Platform", "Sensor", "Workspace", "WorkspaceError"]


class Sensor(Protocol):
    """A fingertip: one tap at a time, raw counts ``[n_samples, n_taxels]`` (uint8).

    ``pose`` and ``key`` are what a simulator needs to produce the tap; a physical sensor ignores
    them, since the world supplies both.
    """

    n_samples: int
    n_taxels: int

    def tap(self, key, pose: EdgePose) -> np.ndarray: ...


class Platform(Protocol):
    """A robot carrying a sensor over the table (x-y) and tapping it down (z)."""

    workspace: Workspace

    def move_to(self, x_mm: float, y_mm: float) -> None:
        """Move the sensor; raise `WorkspaceError` and stay put if the target is unreachable."""
        ...

    def position(self) -> tuple[float, float]: ...

    def tap(self) -> np.ndarray:
        """Tap at the current position: raw counts ``[n_samples, n_taxels]`` (uint8)."""
        ...


class WorkspaceError(ValueError):
    """A move the platform refused; the platform has not moved."""


@dataclass(frozen=True)
class Workspace:
    """Travel limits of the x-y platform in mm (Yamaha XY: 650 mm x 300 mm); ValueError unless
    each is a finite number and each axis's lower limit is below its upper."""

    x_min_mm: float = 0.0
    x_max_mm: float = 650.0
    y_min_mm: float = 0.0
    y_max_mm: float = 300.0

    def __post_init__(self):
        for axis in ("x", "y"):
            low, high = getattr(self, f"{axis}_min_mm"), getattr(self, f"{axis}_max_mm")
            if not all(isinstance(v, numbers.Real) and math.isfinite(v) for v in (low, high)):
                raise ValueError(f"the {axis} limits must be finite numbers of mm, got "
                                 f"[{low!r}, {high!r}]")  # fmt: skip
            if not low < high:
                raise ValueError(f"the {axis} limits are inverted or empty: [{low:g}, {high:g}]")

    def check(self, x_mm: float, y_mm: float) -> None:
        """Raise `WorkspaceError` naming the coordinate if (x, y) is not a pair of real numbers
        within the limits (a string is refused, not parsed)."""
        for name, value, low, high in (
            ("x_mm", x_mm, self.x_min_mm, self.x_max_mm),
            ("y_mm", y_mm, self.y_min_mm, self.y_max_mm),
        ):
            try:
                if isinstance(value, str | bytes):
                    raise TypeError
                value = float(value)
            except (TypeError, ValueError):
                raise WorkspaceError(f"{name} must be a number of mm, got {value!r}") from None
            if not math.isfinite(value):
                raise WorkspaceError(f"{name} must be finite, got {value!r}")
            if not low <= value <= high:
                raise WorkspaceError(
                    f"{name}={value:g} is outside the workspace [{low:g}, {high:g}] mm"
                )
