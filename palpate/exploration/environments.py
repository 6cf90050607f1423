"""Environments: a sensor pose in, a tap out (the paper's offline mode, or fresh simulation).

Poses are clamped to the explored band: past its ends the band looks like its ends (air, or the
flat surface). An environment also makes the *observer* the experiments call at every tap,
``observe(key, angle_deg, offset_mm) -> log_lik [n_classes]``; by default the likelihood of a
tap, but an environment with a finite set of taps precomputes their likelihoods once.
"""

from __future__ import annotations

from typing import Protocol

import jax
import jax.numpy as jnp
import xarray as xr

from palpate.io.fingertip import FingertipParams, simulate_taps
from palpate.models.classes import ClassSpace
from palpate.models.data import N_SAMPLES, N_TAXELS, validate

__all__ = ["DatasetEnvironment", "Environment", "SimulatedEnvironment"]


class Environment(Protocol):
    """What the experiments need of the world."""

    classes: ClassSpace

    def tap(self, key, angle_deg, offset_mm) -> jnp.ndarray:
        """A tap ``[100, 12]`` at an edge pose (jittable)."""
        ...

    def observer(self, likelihood, params):
        """``observe(key, angle_deg, offset_mm) -> [n_classes]`` log-likelihoods (jittable)."""
        ...


class _TapObserver:
    """What environments share: the default observer and the clamping to the band."""

    def observer(self, likelihood, params):
        def observe(key, angle_deg, offset_mm):
            return likelihood.log_likelihood(params, self.tap(key, angle_deg, offset_mm))

        return observe

    def clamp(self, offset_mm):
        """Displacement from the start of the band, clamped to the band's recorded range."""
        last = self.classes.displacements_mm[-1]
        return jnp.clip(offset_mm + self.classes.edge_mm, 0.0, last)


class SimulatedEnvironment(_TapObserver):
    """Fresh taps from the simulated fingertip at continuous poses (clamped to the band)."""

    def __init__(self, params: FingertipParams = FingertipParams(),
                 classes: ClassSpace = ClassSpace()):  # fmt: skip
        self.params, self.classes = params, classes

    def tap(self, key, angle_deg, offset_mm):
        offset = self.clamp(offset_mm) - self.classes.edge_mm
        return simulate_taps(self.params, key, angle_deg, offset)


class DatasetEnvironment(_TapObserver):
    """The paper's offline mode: the object is built from a recorded (test) dataset.

    A pose maps to the orientation class nearest its edge's normal and to the position class
    holding its displacement (clamped to the band); the tap is drawn uniformly, with the key,
    among the recorded taps of that position class (its 5 steps), as the paper's grouping of 5
    taps per class intends: the sensor never gets the same recorded tap for free every time.
    """

    def __init__(self, dataset: xr.Dataset, classes: ClassSpace = ClassSpace()):
        validate(dataset, classes, source="environment dataset")
        self.classes = classes
        self.taps = jnp.asarray(dataset["taps"].values)  # [orientation, step, sample, taxel]

    def _index(self, key, angle_deg, offset_mm):
        c = self.classes
        angle = c.angle_class_of(angle_deg)
        position = c.position_class_of(self.clamp(offset_mm))
        step = position * c.steps_per_position + jax.random.randint(
            key, (), 0, c.steps_per_position
        )
        return angle, step

    def tap(self, key, angle_deg, offset_mm):
        return self.taps[self._index(key, angle_deg, offset_mm)]

    def log_likelihood_table(self, likelihood, params) -> jnp.ndarray:
        """Every recorded tap's log-likelihood: ``[orientation, step, n_classes]``."""
        flat = self.taps.reshape(-1, N_SAMPLES, N_TAXELS)
        table = jnp.concatenate([likelihood.log_likelihood(params, flat[i : i + 90])
                                 for i in range(0, flat.shape[0], 90)])  # fmt: skip
        return table.reshape(*self.taps.shape[:2], -1)

    def observer(self, likelihood, params):
        """Looks up the drawn tap's log-likelihood in a table computed once."""
        table = self.log_likelihood_table(likelihood, params)

        def observe(key, angle_deg, offset_mm):
            return table[self._index(key, angle_deg, offset_mm)]

        return observe
