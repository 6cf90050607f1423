import jax
import jax.numpy as jnp
import numpy as np
import pytest

from palpate.adaptation import Active, strategy_named
from palpate.exploration.perception import active_perception
from palpate.models import ClassSpace

SPACE = ClassSpace()


def peaked(angle_class, position_class, nats=30.0):
    """A tap's log-likelihood that all but settles the class."""
    return nats * jax.nn.one_hot(angle_class * SPACE.n_positions + position_class,
                                 SPACE.n_classes)  # fmt: skip


@pytest.mark.parametrize("normal_deg", [None, 123.4])
@pytest.mark.parametrize("angle, position", [(0, 3), (18, 9), (40, 17), (71, 0)])
def test_a_tap_moves_u_fix_minus_u_hat_along_the_normal_given_or_perceived(angle, position,
                                                                         normal_deg):  # fmt: skip
    kernel = active_perception(Active(), SPACE, u_fix=9)
    state, _ = kernel.prior(kernel.init(), jnp.array([10.0, 20.0]))
    # evidence, no decision
    state = kernel.tap(state, peaked(angle, position, nats=3.0), 0.99, normal_deg)
    assert not bool(state.evidence.crossed) and int(state.evidence.taps) == 1
    assert (int(state.evidence.angle), int(state.evidence.position)) == (angle, position)
    assert int(state.move) == 9 - position
    normal = np.deg2rad(angle * SPACE.angle_step_deg if normal_deg is None else normal_deg)
    step = (9 - position) * SPACE.position_step_mm * np.array([np.cos(normal), np.sin(normal)])
    np.testing.assert_allclose(state.xy, np.array([10.0, 20.0]) + step, atol=1e-5)


def test_once_decided_the_sensor_stays_and_the_strategy_concludes():
    kernel = active_perception(strategy_named("weighted_prior"), SPACE, u_fix=9)
    strategy_state = kernel.init()
    state, strategy_state = kernel.prior(strategy_state, jnp.zeros(2))
    state = kernel.tap(state, peaked(30, 4), 0.9)
    assert bool(state.evidence.crossed) and int(state.move) == 0
    np.testing.assert_array_equal(state.xy, np.zeros(2))
    strategy_state, conclusion = kernel.conclude(strategy_state, state)
    assert (int(conclusion.angle), int(conclusion.position)) == (30, 4)
    assert int(strategy_state.decisions) == 1
