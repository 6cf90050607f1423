import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from jax.scipy.special import logsumexp

from palpate.adaptation import BayesForward, PigForward, forward_named, predict, uniform_positions
from palpate.adaptation.forward import shift_divergences, signed_shift
from palpate.inference import log_angle_marginal
from palpate.models import ClassSpace

SPACE = ClassSpace()
L = SPACE.n_angles


def log_normalised(x):
    return x - logsumexp(x, -1, keepdims=True)


def random_posterior(key):
    return log_normalised(2.0 * jax.random.normal(key, (SPACE.n_classes,)))


def sharp_angle(angle, probability=0.99):
    p = np.full(L, (1 - probability) / (L - 1))
    p[angle % L] = probability
    return jnp.log(jnp.asarray(p, jnp.float32))


def test_prediction_is_the_angle_marginal_rolled_by_each_shift_with_uniform_positions():
    posterior = random_posterior(jax.random.PRNGKey(0))
    angle = np.exp(np.asarray(posterior)).reshape(L, -1).sum(-1)
    shifts = np.asarray(jax.nn.softmax(jax.random.normal(jax.random.PRNGKey(1), (L,))))
    expected = sum(s * np.roll(angle, d) for d, s in enumerate(shifts))
    log_angle = log_angle_marginal(posterior, SPACE)
    predicted = uniform_positions(predict(log_angle, jnp.asarray(shifts)), SPACE)
    got = np.exp(np.asarray(predicted)).reshape(L, -1)
    np.testing.assert_allclose(got, np.repeat(expected[:, None] / 18, 18, 1), rtol=1e-4)
    one_hot = predict(log_angle, jax.nn.one_hot(3, L))
    np.testing.assert_allclose(np.exp(np.asarray(one_hot)), np.roll(angle, 3), rtol=1e-4)
    # the paper's learner predicts with one shift: the roll itself, every other term a zero
    peak = log_angle.max()
    rolled = jax.jit(lambda a: jnp.log(jnp.roll(jnp.exp(a - peak), 3)) + peak)(log_angle)
    np.testing.assert_array_equal(one_hot, rolled)


def test_shift_divergences_are_kl_to_each_roll():
    keys = jax.random.split(jax.random.PRNGKey(2))
    previous, current = (log_normalised(jax.random.normal(k, (L,))) for k in keys)
    p, q = np.exp(np.asarray(current)), np.exp(np.asarray(previous))
    expected = [np.sum(p * np.log(p / np.roll(q, d))) for d in range(L)]
    np.testing.assert_allclose(shift_divergences(previous, current), expected, rtol=1e-4)
    ruled_out = current.at[0].set(-jnp.inf)  # an angle with no mass adds nothing, not NaN
    assert np.isfinite(np.asarray(shift_divergences(previous, ruled_out))).all()


@given(st.integers(-500, 500))
def test_signed_shift_is_the_same_roll_in_minus_half_to_half(shift):
    signed = int(signed_shift(jnp.int32(shift % L), L))
    assert -L // 2 < signed <= L // 2 and (signed - shift) % L == 0


def test_pig_update_is_eq_14_to_17():
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    beliefs = [log_normalised(jax.random.normal(k, (L,))) for k in keys]
    learner = PigForward()
    state, gamma = learner.init(SPACE), np.full(L, 1 / L)
    for tau, (previous, current) in enumerate(zip(beliefs, beliefs[1:], strict=False), 1):
        state = learner.learn(state, previous, current)
        reward = np.exp(-np.asarray(shift_divergences(previous, current), float))
        pig = reward / reward.sum()  # Eq. 14-15, normalised by gamma
        gamma = ((tau - 1) / tau * gamma + 1 / (tau * L)) * pig  # Eq. 17
        gamma /= gamma.sum()  # eta
        np.testing.assert_allclose(np.exp(state.log_weights), gamma, rtol=1e-4, atol=1e-7)
    assert int(learner.delta(state)) == int(np.argmax(gamma))  # Eq. 18


def test_bayes_update_adds_the_expected_count_of_each_shift():
    keys = jax.random.split(jax.random.PRNGKey(4))
    previous, current = (log_normalised(jax.random.normal(k, (L,))) for k in keys)
    learner = BayesForward(pseudo_count=0.5)
    state = learner.learn(learner.init(SPACE), previous, current)
    p, q = np.exp(np.asarray(previous)), np.exp(np.asarray(current))
    expected = 0.5 + np.array([np.sum(np.roll(p, d) * q) for d in range(L)])
    np.testing.assert_allclose(np.exp(state.log_weights), expected, rtol=1e-4)
    np.testing.assert_allclose(learner.shift_probs(state), expected / expected.sum(), rtol=1e-4)


@pytest.mark.parametrize("learner", [PigForward(), BayesForward()], ids=["paper", "bayes"])
@pytest.mark.parametrize("k", [1, 3, -2])
def test_learners_find_a_constant_shift(learner, k):
    state = learner.init(SPACE)
    for tau in range(6):
        state = learner.learn(state, sharp_angle(5 + k * tau), sharp_angle(5 + k * (tau + 1)))
        assert int(signed_shift(learner.delta(state), L)) == k


def test_forward_named():
    assert isinstance(forward_named("bayes"), BayesForward)
    with pytest.raises(ValueError, match="unknown forward model 'x'"):
        forward_named("x")
