"""The perceptual classes: (position, angle) pairs, and their hierarchy as a numpyro model.

A class is the sensor's pose relative to the local edge of the object: an angle class (the
edge orientation, 5 deg apart) and a position class (1 mm of displacement along the object's
radius, grouping consecutive recorded steps). Class indices are angle-major,
``index = angle_class * n_positions + position_class``, so a belief ``[..., n_classes]`` reshapes
to ``[..., n_angles, n_positions]`` without copying.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
from numpyro.ops.indexing import Vindex

__all__ = ["ClassPrior", "ClassSpace"]


class ClassSpace(NamedTuple):
    """The grid of perceptual classes.

    Attributes:
        n_angles: number of angle classes, evenly covering 360 deg.
        n_positions: number of position classes along the explored band.
        position_step_mm: width of one position class.
        steps_per_position: recorded displacement steps grouped into one position class.
        edge_mm: displacement at which the band crosses the object's edge; the band runs from
            the flat surface (displacement 0) across the edge to air.
    """

    n_angles: int = 72
    n_positions: int = 18
    position_step_mm: float = 1.0
    steps_per_position: int = 5
    edge_mm: float = 9.0

    @property
    def n_classes(self) -> int:
        return self.n_angles * self.n_positions

    @property
    def angle_step_deg(self) -> float:
        return 360.0 / self.n_angles

    @property
    def displacement_step_mm(self) -> float:
        """The recorded step between taps along the radius."""
        return self.position_step_mm / self.steps_per_position

    @property
    def band_mm(self) -> float:
        """Length of the explored band along the object's radius."""
        return self.n_positions * self.position_step_mm

    @property
    def angles_deg(self) -> np.ndarray:
        """Angle of each angle class, ``[n_angles]``: 0, 5, ..., 355."""
        return np.arange(self.n_angles) * self.angle_step_deg

    @property
    def displacements_mm(self) -> np.ndarray:
        """Displacement of each recorded step from the start of the band, ``[n_steps]``."""
        n_steps = self.n_positions * self.steps_per_position
        return np.round(np.arange(n_steps) * self.displacement_step_mm, 6)

    @property
    def positions_mm(self) -> np.ndarray:
        """Centre of each position class, ``[n_positions]``: the mean displacement of its steps."""
        return self.displacements_mm.reshape(self.n_positions, self.steps_per_position).mean(-1)

    def index(self, position_class, angle_class):
        """Class index of (position class, angle class); works on arrays."""
        return angle_class * self.n_positions + position_class

    def position_class(self, index):
        return index % self.n_positions

    def angle_class(self, index):
        return index // self.n_positions

    def angle_class_of(self, angle_deg):
        """Nearest angle class of an edge orientation in degrees (any real value, wrapped)."""
        return jnp.round(jnp.asarray(angle_deg) / self.angle_step_deg).astype(int) % self.n_angles

    def position_class_of(self, displacement_mm):
        """Position class holding a displacement from the start of the band, clamped to the band."""
        k = jnp.floor(jnp.asarray(displacement_mm) / self.position_step_mm).astype(int)
        return jnp.clip(k, 0, self.n_positions - 1)

    def off_band(self, offset_mm):
        """Whether a sensor ``offset_mm`` past the edge is off the explored band (further than
        ``edge_mm`` over the object or than the band's rest over air): there the taps are those
        of the band's ends, and the pose's class is not what the sensor perceives. Arrays."""
        displacement = np.asarray(offset_mm) + self.edge_mm
        return (displacement < 0.0) | (displacement > self.band_mm)

    def class_of(self, angle_deg, displacement_mm):
        """Class index of a pose given in physical units."""
        return self.index(self.position_class_of(displacement_mm), self.angle_class_of(angle_deg))

    def angle_deg_of(self, index):
        """Angle in degrees of a class index."""
        return self.angle_class(index) * self.angle_step_deg

    def position_mm_of(self, index):
        """Position-class centre in mm of a class index."""
        return jnp.asarray(self.positions_mm)[self.position_class(index)]

    def class_errors(self, angle_hat, position_hat, angle_true, position_true):
        """Absolute errors between estimated and true classes, as the paper measures them: the
        angle in deg (the shorter way round the circle), the position in mm. Arrays ``[...]``."""
        d = np.abs(np.asarray(angle_hat) - np.asarray(angle_true)) % self.n_angles
        angle_deg = np.minimum(d, self.n_angles - d) * self.angle_step_deg
        position_mm = np.abs(np.asarray(position_hat) - np.asarray(position_true))
        return angle_deg, position_mm * self.position_step_mm

    def prior_tables(self, angle_probs, position_probs):
        """The hierarchy's ``[n_angles]`` and ``[n_angles, n_positions]`` prior tables from
        `hierarchy`'s arguments, uniform where None."""
        if angle_probs is None:
            angle_probs = jnp.full(self.n_angles, 1.0 / self.n_angles)
        if position_probs is None:
            position_probs = jnp.full(self.n_positions, 1.0 / self.n_positions)
        shape = (self.n_angles, self.n_positions)
        return jnp.asarray(angle_probs), jnp.broadcast_to(jnp.asarray(position_probs), shape)

    def hierarchy(self, angle_probs=None, position_probs=None):
        """The class hierarchy as a numpyro program: ``angle ~ Cat``, ``position | angle ~ Cat``.

        Args:
            angle_probs: ``[n_angles]`` prior over angle classes; uniform if None.
            position_probs: ``[n_angles, n_positions]`` prior over positions given each angle,
                or ``[n_positions]`` shared by all angles; uniform if None.

        Returns:
            ``(angle_class, position_class)``; the class index is recorded as the deterministic
            site ``"class"``. Written for enumeration: the indices may be broadcast arrays.
        """
        angle_probs, position_probs = self.prior_tables(angle_probs, position_probs)
        angle = numpyro.sample("angle", dist.Categorical(probs=angle_probs))
        position = numpyro.sample("position", dist.Categorical(Vindex(position_probs)[angle]))
        numpyro.deterministic("class", self.index(position, angle))
        return angle, position

    def log_prior(self, angle_probs=None, position_probs=None) -> jnp.ndarray:
        """Log prior over class indices, ``[n_classes]``, of the same hierarchy, in closed form."""
        angle_probs, position_probs = self.prior_tables(angle_probs, position_probs)
        joint = jnp.log(angle_probs)[:, None] + jnp.log(position_probs)
        return joint.reshape(-1)


class ClassPrior(NamedTuple):
    """A prior over the classes: the hierarchy's two tables (`ClassSpace.hierarchy`).

    Attributes:
        angle_probs: ``[n_angles]``, uniform if None.
        position_probs: ``[n_angles, n_positions]`` (given each angle) or ``[n_positions]``
            (shared), uniform if None.
    """

    angle_probs: Any = None
    position_probs: Any = None

    def log_prior(self, classes: ClassSpace) -> jnp.ndarray:
        """``[n_classes]``, as `ClassSpace.log_prior`."""
        return classes.log_prior(self.angle_probs, self.position_probs)

    def check(self, classes: ClassSpace) -> ClassPrior:
        """This prior as float32 arrays; ValueError unless its tables have the class space's
        shapes and are probabilities (finite, >= 0, each summing to 1 within 1e-4)."""
        tables = {}
        grid = (classes.n_angles, classes.n_positions)
        for name, shapes in (("angle_probs", [(classes.n_angles,)]),
                             ("position_probs", [(classes.n_positions,), grid])):  # fmt: skip
            value = getattr(self, name)
            if value is None:
                tables[name] = None
                continue
            value = np.asarray(value, np.float64)
            if value.shape not in shapes:
                raise ValueError(f"{name} must have shape {' or '.join(map(str, shapes))}, got "
                                 f"{value.shape}")  # fmt: skip
            if not np.isfinite(value).all() or (value < 0).any():
                raise ValueError(f"{name} must hold finite probabilities >= 0")
            if np.abs(value.sum(-1) - 1.0).max() > 1e-4:
                raise ValueError(f"{name} must sum to 1 (over the last axis), got sums "
                                 f"{np.round(value.sum(-1), 6).ravel()[:5]}")  # fmt: skip
            tables[name] = jnp.asarray(value / value.sum(-1, keepdims=True), jnp.float32)
        return ClassPrior(**tables)
