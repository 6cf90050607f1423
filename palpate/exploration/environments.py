"""Environments: a sensor pose in, a tap out (the paper's offline mode, or fresh simulation).

Poses are clamped to the explored band: past its ends the band looks like its ends (air, or the
flat surface). An environment also makes the *observer* the experiments call at every tap,
``observe(key, angle_deg, offset_mm)``; by default the log-likelihood of a tap ``[n_classes]``,
but an environment with a finite set of taps precomputes their likelihoods once, scaled for the
filter (`palpate.inference.TapLikelihood`).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple, Protocol

import jax
import jax.numpy as jnp
import xarray as xr
from jax.tree_util import Partial

from palpate.inference.filtering import tap_likelihood
from palpate.models.classes import ClassSpace
from palpate.models.data import N_SAMPLES, N_TAXELS, validate
from palpate.types import Array, Observe, PRNGKeyArray, Scalar, UInt8
from palpate.world.fingertip import (
    FingertipParams,
    FingertipSession,
    nominal_session,
    simulate_taps,
)

__all__ = ["SCALED_SPAN", "DatasetEnvironment", "Environment", "SimulatedEnvironment"]


class Environment(Protocol):
    """What the experiments need of the world."""

    classes: ClassSpace

    def tap(self, key: PRNGKeyArray, angle_deg: Scalar, offset_mm: Scalar
            ) -> UInt8[Array, "n_samples n_taxels"]:  # fmt: skip
        """A tap ``[100, 12]`` at an edge pose (jittable)."""
        ...

    def observer(self, likelihood, params) -> Observe:
        """``observe(key, angle_deg, offset_mm)``: a tap's ``[n_classes]`` log-likelihoods or
        its `palpate.inference.TapLikelihood` (jittable)."""
        ...


class _TapObserver:
    """What environments share: the default observer and the clamping to the band."""

    def observer(self, likelihood, params):
        # a Partial, its arrays leaves: a jitted experiment takes them as arguments, not constants
        return Partial(partial(self._observe_tap, likelihood), params)

    def _observe_tap(self, likelihood, params, key, angle_deg, offset_mm):
        return likelihood.log_likelihood(params, self.tap(key, angle_deg, offset_mm))

    def clamp(self, offset_mm):
        """Displacement from the start of the band, clamped to the band's recorded range."""
        return clamp_to_band(self.classes, offset_mm)


def clamp_to_band(classes: ClassSpace, offset_mm):
    """`_TapObserver.clamp` for ``classes``."""
    return jnp.clip(offset_mm + classes.edge_mm, 0.0, classes.displacements_mm[-1])


class SimulatedEnvironment(_TapObserver):
    """Fresh taps from the simulated fingertip at continuous poses (clamped to the band), in one
    session (`palpate.world.fingertip.FingertipSession`; the nominal fingertip if None). The pose
    is where the sensor really is, so the session's placement of the object plays no part."""

    def __init__(self, params: FingertipParams = FingertipParams(),
                 classes: ClassSpace = ClassSpace(),
                 session: FingertipSession | None = None):  # fmt: skip
        self.params, self.classes = params, classes
        self.session = nominal_session(params) if session is None else session

    def tap(self, key, angle_deg, offset_mm):
        offset = self.clamp(offset_mm) - self.classes.edge_mm
        return simulate_taps(self.params, key, angle_deg, offset, self.session)


SCALED_SPAN = 60.0
"""The most nats a tap's log-likelihood may span within an angle for `DatasetEnvironment` to
scale its table (the histogram's span at most 20): a ratio then holds at least ``exp(-60)``,
so neither it nor the filter's sums over positions underflow float32 (1.2e-38, 87 nats)."""


class DatasetEnvironment(_TapObserver):
    """The paper's offline mode: the object is built from a recorded (test) dataset.

    A pose maps to the orientation class nearest its edge's normal, and its displacement
    (clamped to the band) to the ``n_nearest`` recorded steps nearest it; the tap is drawn
    uniformly, with the key, among those. Three by default: the nearest step and one either side
    (a window shifted inward at the band's ends), so repeated taps at one pose are never one tap
    counted again, yet every tap was recorded within one step (0.2 mm) of the pose, far inside
    its position class's 1 mm, and centred on it.
    """

    def __init__(self, dataset: xr.Dataset, classes: ClassSpace = ClassSpace(),
                 n_nearest: int = 3):  # fmt: skip
        validate(dataset, classes, source="environment dataset")
        n_steps = classes.n_positions * classes.steps_per_position
        if not 1 <= n_nearest <= n_steps:
            raise ValueError(f"n_nearest must be in 1..{n_steps}, got {n_nearest}")
        self.classes, self.n_nearest = classes, n_nearest
        self.taps = jnp.asarray(dataset["taps"].values)  # [orientation, step, sample, taxel]

    def tap(self, key, angle_deg, offset_mm):
        return self.taps[_NearestTap(self.classes, self.n_nearest).index(key, angle_deg, offset_mm)]

    def log_likelihood_table(self, likelihood, params) -> jnp.ndarray:
        """Every recorded tap's log-likelihood: ``[orientation, step, n_classes]``."""
        flat = self.taps.reshape(-1, N_SAMPLES, N_TAXELS)
        table = jnp.concatenate([likelihood.log_likelihood(params, flat[i : i + 90])
                                 for i in range(0, flat.shape[0], 90)])  # fmt: skip
        return table.reshape(*self.taps.shape[:2], -1)

    def observer(self, likelihood, params):
        """Looks up the drawn tap's likelihood in a table computed once, an argument of the
        jitted experiment, not a constant XLA would fold (36 MB for the default dataset). The
        table is scaled for the filter (`palpate.inference.tap_likelihood`: the exponentials
        paid here, not at every tap) where no tap's log-likelihood spans more than `SCALED_SPAN`
        nats within an angle; a table that does stays in logarithms, which the filter scales
        tap by tap, retaking in logarithms a tap whose products underflow."""
        table = self.log_likelihood_table(likelihood, params)
        grid = table.reshape(*table.shape[:-1], self.classes.n_angles, -1)
        if float(jnp.max(grid.max(-1) - grid.min(-1))) <= SCALED_SPAN:
            table = tap_likelihood(table, self.classes)
        return Partial(_NearestTap(self.classes, self.n_nearest), table)


class _NearestTap(NamedTuple):
    """Which recorded tap a pose draws (`DatasetEnvironment`); called, that tap's row of a
    table. A value, not a bound method: two environments alike are one observer to `jax.jit`,
    so the experiments of a sweep's cells share one compiled program."""

    classes: ClassSpace
    n_nearest: int

    def index(self, key, angle_deg, offset_mm):
        c = self.classes
        n_steps = c.n_positions * c.steps_per_position
        nearest = jnp.round(clamp_to_band(c, offset_mm) / c.displacement_step_mm).astype(int)
        first = jnp.clip(nearest - (self.n_nearest - 1) // 2, 0, n_steps - self.n_nearest)
        return c.angle_class_of(angle_deg), first + jax.random.randint(key, (), 0, self.n_nearest)

    def __call__(self, table, key, angle_deg, offset_mm):
        index = self.index(key, angle_deg, offset_mm)
        return jax.tree.map(lambda t: t[index], table)
