import jax
import numpy as np
import pytest

from palpate.exploration import DatasetEnvironment, SimulatedEnvironment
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


def test_dataset_taps_come_from_the_pose_class(environment):
    steps = set()
    for i in range(30):
        tap = environment.tap(jax.random.PRNGKey(i), 81.0, 0.3)  # angle class 16, displacement 9.3
        orientation, step = which_step(environment, tap)
        assert orientation == 16 and step // 5 == 9
        steps.add(step)
    assert len(steps) > 2  # drawn among the class's five recorded taps, not always the same


@pytest.mark.parametrize("offset_mm, position_class", [(25.0, 17), (-30.0, 0), (8.79, 17)])
def test_dataset_poses_are_clamped_to_the_band(environment, offset_mm, position_class):
    _, step = which_step(environment, environment.tap(jax.random.PRNGKey(0), 0.0, offset_mm))
    assert step // 5 == position_class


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
    np.testing.assert_allclose(observe(key, 200.0, -1.2), expected, rtol=1e-5, atol=1e-6)
