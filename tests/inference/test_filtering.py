"""The exact filter against brute force: plain NumPy loops over classes and taps."""

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp

from palpate.inference import (
    angle_marginal,
    decide,
    extend_belief,
    fold_belief,
    map_estimate,
    marginals,
    shift_positions,
    update,
)
from palpate.models import ClassSpace

SPACE = ClassSpace()
SMALL = ClassSpace(n_angles=5, n_positions=4, position_step_mm=4.5, steps_per_position=1)


def random_belief(rng, shape=(), classes=SPACE, size=None):
    size = classes.n_classes if size is None else size
    return np.log(rng.dirichlet(np.ones(size), size=shape)).astype(np.float32)


def random_tracked(rng, shape=(), classes=SPACE):
    return random_belief(rng, shape, classes, classes.n_angles * classes.n_tracked)


def brute_force_shift(probs, move, classes):
    """Tracked probability moved position by position (piling up past the margin)."""
    k = classes.n_tracked
    out = np.zeros((classes.n_angles, k))
    grid = np.asarray(probs).reshape(classes.n_angles, k)
    for a in range(classes.n_angles):
        for j in range(k):
            out[a, min(max(j + move, 0), k - 1)] += grid[a, j]
    return out.ravel()


def brute_force_extend(probs, classes):
    grid = np.asarray(probs).reshape(classes.n_angles, classes.n_positions)
    out = np.zeros((classes.n_angles, classes.n_tracked))
    out[:, classes.margin : classes.margin + classes.n_positions] = grid
    return out.ravel()


def brute_force_fold(probs, classes):
    """A tracked position past an end of the band counts as the end's class."""
    grid = np.asarray(probs).reshape(classes.n_angles, classes.n_tracked)
    out = np.zeros((classes.n_angles, classes.n_positions))
    for j in range(classes.n_tracked):
        out[:, min(max(j - classes.margin, 0), classes.n_positions - 1)] += grid[:, j]
    return out.ravel()


def brute_force_episode(log_prior, log_liks, moves, threshold, classes):
    """Eq. 1 and 8 tap by tap over the tracked positions, a tap past the band's ends seen as
    the end's: (taps used, decided, posterior over the classes)."""
    belief = brute_force_extend(np.exp(log_prior), classes)
    seen = np.clip(np.arange(classes.n_tracked) - classes.margin, 0, classes.n_positions - 1)
    for t in range(len(log_liks)):
        belief = brute_force_shift(belief, int(moves[t]), classes)
        lik = np.exp(log_liks[t]).reshape(classes.n_angles, classes.n_positions)[:, seen]
        belief = belief * lik.ravel()
        belief = belief / belief.sum()
        if belief.reshape(classes.n_angles, -1).sum(-1).max() > threshold:
            return t + 1, True, brute_force_fold(belief, classes)
    return len(log_liks), False, brute_force_fold(belief, classes)


def test_update_is_bayes_rule_normalised_by_the_evidence():
    rng = np.random.default_rng(0)
    prior, log_lik = random_belief(rng, (3,)), rng.normal(size=(3, 1296)).astype(np.float32)
    posterior, log_evidence = update(prior, log_lik)
    expected = np.exp(prior) * np.exp(log_lik)
    np.testing.assert_allclose(np.exp(posterior), expected / expected.sum(-1, keepdims=True),
                               rtol=1e-5, atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(log_evidence, np.log(expected.sum(-1)), rtol=1e-5)


def test_marginals_and_map():
    rng = np.random.default_rng(1)
    belief = random_belief(rng, (2,))
    position, angle = marginals(belief)
    grid = np.exp(belief).reshape(2, 72, 18)
    np.testing.assert_allclose(position, grid.sum(1), rtol=1e-5)
    np.testing.assert_allclose(angle, grid.sum(2), rtol=1e-5)
    np.testing.assert_allclose(angle_marginal(belief), angle, rtol=1e-6)
    a, k = map_estimate(belief)
    np.testing.assert_array_equal(a, grid.sum(2).argmax(-1))
    np.testing.assert_array_equal(k, grid.sum(1).argmax(-1))


@settings(max_examples=40, deadline=None)
@given(move=st.integers(-40, 40), seed=st.integers(0, 2**16))
def test_shift_matches_brute_force(move, seed):
    belief = random_tracked(np.random.default_rng(seed))
    shifted = np.exp(shift_positions(belief, move))
    np.testing.assert_allclose(shifted, brute_force_shift(np.exp(belief), move, SPACE), atol=1e-6)
    np.testing.assert_allclose(shifted.sum(), 1.0, rtol=1e-5)  # nothing is lost at the ends


def test_shift_is_batched_over_moves():
    rng = np.random.default_rng(2)
    belief, moves = random_tracked(rng, (4,), SMALL), np.array([-5, -1, 0, 3])
    shifted = np.exp(shift_positions(belief, moves, SMALL))
    for i, m in enumerate(moves):
        np.testing.assert_allclose(shifted[i], brute_force_shift(np.exp(belief[i]), m, SMALL),
                                   atol=1e-6)  # fmt: skip


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_extend_then_fold_is_the_identity(seed):
    belief = random_belief(np.random.default_rng(seed), (3,))
    tracked, probs = extend_belief(belief)
    np.testing.assert_allclose(np.exp(tracked), probs, atol=1e-7)
    np.testing.assert_allclose(np.exp(fold_belief(tracked)), np.exp(belief), atol=1e-6)
    spread = random_tracked(np.random.default_rng(seed))  # mass past the ends too
    np.testing.assert_allclose(np.exp(fold_belief(spread)),
                               brute_force_fold(np.exp(spread), SPACE), atol=1e-6)  # fmt: skip


def test_a_sensor_moved_off_the_band_and_back_is_where_the_filter_says():
    """Tap 1 at the initial position, a move, tap 2, a move back, tap 3: the filter agrees with a
    filter over the initial class that knows where each tap was (seen as the band's end past
    it), for moves past either end within the margin; the end's class alone (the band clamped at
    every move) would put the sensor back too far."""
    rng = np.random.default_rng(3)
    k = SPACE.n_positions
    prior = np.full(SPACE.n_classes, -np.log(SPACE.n_classes), np.float32)
    log_liks = rng.normal(scale=2.0, size=(3, SPACE.n_classes)).astype(np.float32)
    for there, back in ((-9, 4), (-3, 3), (0, 0), (2, -5), (9, -9)):
        filtered = decide(prior, log_liks, 1.0, moves=np.array([0, there, back])).log_posterior
        start = np.arange(k)
        seen = [start, np.clip(start + there, 0, k - 1), np.clip(start + there + back, 0, k - 1)]
        initial = prior + sum(log_liks[t].reshape(72, k)[:, seen[t]].ravel() for t in range(3))
        initial = np.exp(initial - logsumexp(initial)).reshape(72, k)
        expected = np.zeros((72, k))
        for j in range(k):
            expected[:, seen[2][j]] += initial[:, j]
        np.testing.assert_allclose(np.exp(filtered), expected.ravel(), atol=1e-6)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**16), threshold=st.sampled_from([0.0, 0.3, 0.6, 0.9, 0.999]))
def test_decide_matches_a_tap_by_tap_loop(seed, threshold):
    rng = np.random.default_rng(seed)
    prior = random_belief(rng, classes=SMALL)
    log_liks = rng.normal(scale=1.5, size=(8, SMALL.n_classes)).astype(np.float32)
    moves = rng.integers(-2, 3, size=8)
    taps, decided, posterior = brute_force_episode(prior, log_liks, moves, threshold, SMALL)
    got = decide(prior, log_liks, threshold, moves=moves, classes=SMALL)
    assert (int(got.taps), bool(got.decided)) == (taps, decided)
    np.testing.assert_allclose(np.exp(got.log_posterior), posterior, atol=1e-5)
    grid = posterior.reshape(SMALL.n_angles, -1)
    assert int(got.angle_class) == grid.sum(1).argmax()
    assert int(got.position_class) == grid.sum(0).argmax()


def test_threshold_zero_decides_at_the_first_tap_and_one_never():
    rng = np.random.default_rng(4)
    log_liks = rng.normal(size=(50, 6, SPACE.n_classes)).astype(np.float32)  # 50 episodes
    prior = SPACE.log_prior()
    first = decide(prior, log_liks, 0.0)
    assert np.all(first.taps == 1) and np.all(first.decided)
    never = decide(prior, log_liks, 1.0, max_taps=4)
    assert np.all(never.taps == 4) and not np.any(never.decided)


def test_vector_of_thresholds_runs_one_episode_each():
    rng = np.random.default_rng(5)
    log_liks = rng.normal(scale=0.8, size=(30, 40, SPACE.n_classes)).astype(np.float32)
    thresholds = np.array([0.0, 0.05, 0.2, 0.5, 0.9])
    out = decide(SPACE.log_prior(), log_liks, thresholds)
    assert out.taps.shape == (5, 30) and out.log_posterior.shape == (5, 30, SPACE.n_classes)
    for i, threshold in enumerate(thresholds):
        single = decide(SPACE.log_prior(), log_liks, threshold)
        np.testing.assert_array_equal(out.taps[i], single.taps)
    assert np.all(np.diff(np.asarray(out.taps), axis=0) >= 0)  # more evidence for higher beta
    assert out.taps[-1].mean() > out.taps[0].mean()


def test_no_underflow_after_50_strong_taps():
    rng = np.random.default_rng(6)
    # plain-sum likelihoods: hundreds of nats between classes at every tap
    log_liks = rng.normal(scale=300.0, size=(50, SPACE.n_classes)).astype(np.float32)
    out = decide(SPACE.log_prior(), log_liks, 1.0, moves=rng.integers(-3, 4, size=50))
    belief = np.exp(np.asarray(out.log_posterior))
    assert np.isfinite(out.log_posterior).any() and not np.isnan(out.log_posterior).any()
    np.testing.assert_allclose(belief.sum(), 1.0, rtol=1e-5)


@pytest.mark.parametrize(
    "kwargs, message",
    [({"threshold": 1.5}, "threshold must be a number or vector in"),
     ({"threshold": -0.1}, "threshold must be"),
     ({"threshold": np.nan}, "threshold must be"),
     ({"max_taps": 7}, r"max_taps must be in \[1, 3\]"),
     ({"max_taps": 0}, "max_taps must be"),
     ({"moves": np.zeros(2, int)}, r"moves must have shape \(3,\)"),
     ({"log_liks": np.zeros((3, 100))}, r"log_liks must have shape \[..., n_taps, 1296\]"),
     ({"log_liks": np.full((3, 1296), np.nan)}, "must not hold NaN"),
     ({"log_prior": np.zeros(10)}, r"log_prior must have shape \[..., 1296\]")],
)  # fmt: skip
def test_bad_input_names_the_argument(kwargs, message):
    args = {"log_prior": SPACE.log_prior(), "log_liks": jnp.zeros((3, SPACE.n_classes)),
            "threshold": 0.5}  # fmt: skip
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        decide(args.pop("log_prior"), args.pop("log_liks"), args.pop("threshold"), **args)
