"""The exact filter against brute force: plain NumPy loops over classes and taps."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp

from palpate.inference import (
    angle_major,
    angle_marginal,
    decide,
    fold_belief,
    map_estimate,
    marginals,
    position_major,
    update,
)
from tests.inference.brute_force import SMALL, SPACE, brute_force_fold, random_belief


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


def test_the_filters_layout_is_the_transposed_grid_and_back():
    belief = random_belief(np.random.default_rng(4), (2,), SMALL)
    grid = belief.reshape(2, SMALL.n_angles, SMALL.n_positions)
    start = position_major(belief, SMALL)
    np.testing.assert_array_equal(start.reshape(2, SMALL.n_positions, -1), grid.transpose(0, 2, 1))
    np.testing.assert_array_equal(angle_major(start, SMALL), belief)


@settings(max_examples=40, deadline=None)
@given(moved=st.integers(-40, 40), seed=st.integers(0, 2**16))
def test_fold_matches_brute_force(moved, seed):
    belief = random_belief(np.random.default_rng(seed))
    folded = np.exp(fold_belief(position_major(belief), moved))
    np.testing.assert_allclose(folded, brute_force_fold(np.exp(belief), moved, SPACE), atol=1e-6)
    np.testing.assert_allclose(folded.sum(), 1.0, rtol=1e-5)  # nothing is lost at the ends
    if moved == 0:
        np.testing.assert_allclose(folded, np.exp(belief), atol=1e-6)


def test_fold_is_batched_over_moves():
    rng = np.random.default_rng(2)
    belief, moved = random_belief(rng, (4,), SMALL), np.array([-5, -1, 0, 3])
    folded = np.exp(fold_belief(position_major(belief, SMALL), moved, SMALL))
    for i, m in enumerate(moved):
        np.testing.assert_allclose(folded[i], brute_force_fold(np.exp(belief[i]), m, SMALL),
                                   atol=1e-6)  # fmt: skip
    one = SMALL._replace(n_positions=1)  # a band of one class: every move stays in it
    belief = random_belief(rng, (4,), one)
    for i, m in enumerate(moved):
        folded = np.exp(fold_belief(position_major(belief[i], one), m, one))
        np.testing.assert_allclose(folded, brute_force_fold(np.exp(belief[i]), m, one), atol=1e-6)


def test_a_sensor_moved_off_the_band_and_back_is_where_the_filter_says():
    """Tap 1 at the initial position, a move, tap 2, a move back, tap 3: the filter agrees with a
    filter over the initial class that knows where each tap was (seen as the band's end past
    it), however far past either end; the end's class alone (the band clamped at every move)
    would put the sensor back too far."""
    rng = np.random.default_rng(3)
    k = SPACE.n_positions
    prior = np.full(SPACE.n_classes, -np.log(SPACE.n_classes), np.float32)
    log_liks = rng.normal(scale=2.0, size=(3, SPACE.n_classes)).astype(np.float32)
    for there, back in ((-30, 25), (-9, 4), (-3, 3), (0, 0), (2, -5), (9, -9), (40, -41)):
        filtered = decide(prior, log_liks, 1.0, moves=np.array([0, there, back])).log_posterior
        start = np.arange(k)
        seen = [start, np.clip(start + there, 0, k - 1), np.clip(start + there + back, 0, k - 1)]
        initial = prior + sum(log_liks[t].reshape(72, k)[:, seen[t]].ravel() for t in range(3))
        initial = np.exp(initial - logsumexp(initial)).reshape(72, k)
        expected = np.zeros((72, k))
        for j in range(k):
            expected[:, seen[2][j]] += initial[:, j]
        np.testing.assert_allclose(np.exp(filtered), expected.ravel(), atol=1e-6)
