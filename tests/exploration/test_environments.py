from typing import NamedTuple

import jax
import numpy as np
import pytest
import scipy.stats

from palpate.exploration import DatasetEnvironment, SimulatedEnvironment
from palpate.exploration.environments import SCALED_SPAN, _NearestTap
from palpate.inference import TapLikelihood, angle_major
from palpate.models import ClassSpace, HistogramLikelihood

SPACE = ClassSpace()


@pytest.fixture(scope="module")
def environment(default_pair):
    return DatasetEnvironment(default_pair[1])


def which_step(environment, tap):
    """(orientation, step) of the recorded tap equal to ``tap``."""
    matches = np.argwhere((np.asarray(environment.taps) == np.asarray(tap)).all(axis=(-2, -1)))
    assert len(matches) == 1
    return tuple(matches[0])


@pytest.mark.parametrize("offset_mm, nearest", [(0.3, 46), (0.21, 46), (-2.05, 35), (-8.99, 1),
                                                (25.0, 88), (-30.0, 1), (8.79, 88)])  # fmt: skip
def test_dataset_taps_come_from_the_steps_nearest_the_pose(environment, offset_mm, nearest):
    """Displacement 9 + offset (clamped to 0-17.8 mm) -> the nearest recorded step and one
    either side (steps of 0.2 mm; at the band's ends the window moves inward)."""
    steps = set()
    for i in range(40):
        tap = environment.tap(jax.random.PRNGKey(i), 81.0, offset_mm)  # angle class 16
        orientation, step = which_step(environment, tap)
        assert orientation == 16
        steps.add(step)
    assert steps == {nearest - 1, nearest, nearest + 1}


@pytest.mark.parametrize("n_nearest", [2, 3, 5])
def test_dataset_taps_are_drawn_uniformly_among_the_nearest(n_nearest):
    """Chi-square against the uniform over the window, 6,000 keys (a draw that favoured one
    step by 10 % would give p ~ 3e-7)."""
    index = _NearestTap(SPACE, n_nearest).index
    keys = jax.random.split(jax.random.PRNGKey(7), 6000)
    _, steps = jax.vmap(index, (0, None, None))(keys, 81.0, 0.3)
    counts = np.bincount(np.asarray(steps) - np.min(steps), minlength=n_nearest)
    assert len(counts) == n_nearest
    assert scipy.stats.chisquare(counts).pvalue > 1e-3


def test_dataset_environment_takes_any_window_of_nearest_steps(default_pair):
    one = DatasetEnvironment(default_pair[1], n_nearest=1)
    taps = {which_step(one, one.tap(jax.random.PRNGKey(i), 0.0, 0.3))[1] for i in range(10)}
    assert taps == {46}
    with pytest.raises(ValueError, match="n_nearest"):
        DatasetEnvironment(default_pair[1], n_nearest=0)


def test_simulated_poses_are_clamped_to_the_band():
    environment = SimulatedEnvironment()
    key = jax.random.PRNGKey(3)
    far = environment.tap(key, 40.0, 30.0)
    np.testing.assert_array_equal(far, environment.tap(key, 40.0, 17.8 - SPACE.edge_mm))
    assert not np.array_equal(far, environment.tap(key, 40.0, 0.0))


def test_dataset_observer_is_the_likelihood_of_the_drawn_tap(environment, default_pair):
    likelihood = HistogramLikelihood()
    params = likelihood.fit(default_pair[0])
    observe = environment.observer(likelihood, params)
    key = jax.random.PRNGKey(5)
    expected = likelihood.log_likelihood(params, environment.tap(key, 200.0, -1.2))
    got = observe(key, 200.0, -1.2)  # scaled angle by angle for the filter
    grid = np.asarray(expected).reshape(SPACE.n_angles, SPACE.n_positions)
    np.testing.assert_allclose(got.log_scales, grid.max(-1), rtol=1e-5, atol=1e-6)
    log_lik = np.log(got.ratios) + np.tile(got.log_scales, SPACE.n_positions)  # position-major
    np.testing.assert_allclose(angle_major(log_lik, SPACE), expected, rtol=1e-5, atol=1e-5)


class _Sharpened(NamedTuple):
    """The histogram's log-likelihood times ``factor``: taps that rule classes out by more."""

    factor: float

    def log_likelihood(self, params, taps):
        return self.factor * HistogramLikelihood().log_likelihood(params, taps)


def test_a_table_is_scaled_only_where_float32_holds_its_ratios(environment, default_pair):
    """The histogram's taps span at most 20 nats within an angle; ten times as sharp, they span
    more than `SCALED_SPAN`, and the table stays in logarithms."""
    params = HistogramLikelihood().fit(default_pair[0])
    key = jax.random.PRNGKey(6)
    for factor in (1.0, 10.0):
        expected = _Sharpened(factor).log_likelihood(params, environment.tap(key, 95.0, 0.4))
        got = environment.observer(_Sharpened(factor), params)(key, 95.0, 0.4)
        assert isinstance(got, TapLikelihood) == (factor == 1.0)
        if factor == 1.0:
            assert float(np.log(got.ratios).min()) >= -SCALED_SPAN
            got = angle_major(np.log(got.ratios) + np.tile(got.log_scales, SPACE.n_positions),
                              SPACE)  # fmt: skip
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-4)
