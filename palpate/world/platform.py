"""A simulated x-y-z platform with an object on its table."""

from __future__ import annotations

import jax
import numpy as np

from palpate.world.fingertip import SimulatedFingertip
from palpate.world.objects import Circle, Contour
from palpate.world.protocols import Sensor, Workspace

__all__ = ["SimulatedPlatform"]


class SimulatedPlatform:
    """A `Platform` whose taps come from a `Sensor` at the pose of the object under it.

    Args:
        key: PRNG key; each tap consumes a fresh subkey, so a platform built with the same key
            and given the same moves yields the same taps.
        sensor: the fingertip (a `SimulatedFingertip` with default parameters if None).
        stimulus: the object on the table (a default `Circle` if None).
        workspace: travel limits.
        start_mm: the initial (x, y) position.
        first_tap: taps already taken with ``key``: the taps continue as those of a platform
            that took them (a resumed collection's).
    """

    def __init__(
        self,
        key,
        sensor: Sensor | None = None,
        stimulus: Contour | None = None,
        workspace: Workspace = Workspace(),
        start_mm: tuple[float, float] = (0.0, 0.0),
        first_tap: int = 0,
    ):
        self.sensor = SimulatedFingertip() if sensor is None else sensor
        self.stimulus = Circle() if stimulus is None else stimulus
        self.workspace = workspace
        workspace.check(*start_mm)
        self._xy = (float(start_mm[0]), float(start_mm[1]))
        self._key = _skip(key, first_tap)

    def move_to(self, x_mm: float, y_mm: float) -> None:
        self.workspace.check(x_mm, y_mm)
        self._xy = (float(x_mm), float(y_mm))

    def position(self) -> tuple[float, float]:
        return self._xy

    def tap(self) -> np.ndarray:
        self._key, key = jax.random.split(self._key)
        return self.sensor.tap(key, self.stimulus.edge_pose(*self._xy))

    def __repr__(self) -> str:
        return (
            f"SimulatedPlatform(sensor={self.sensor!r}, stimulus={self.stimulus!r}, "
            f"workspace={self.workspace!r})"
        )


@jax.jit
def _skip(key, n):
    """``key`` after ``n`` taps: each tap keeps the first half of a split."""
    return jax.lax.fori_loop(0, n, lambda _, k: jax.random.split(k)[0], key)
