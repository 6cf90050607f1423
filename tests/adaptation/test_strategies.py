from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.special import logsumexp

from palpate.adaptation import Active, Weighted, predict, strategy_named, uniform_positions
from palpate.adaptation.strategies import mix, mix_prior
from palpate.exploration.contour import follow_edges
from palpate.inference import evidence, log_angle_marginal, marginals
from palpate.models import ClassPrior, ClassSpace

SPACE = ClassSpace()
COMBINATIONS = [("paper", "paper"), ("paper", "dbn"), ("bayes", "paper"), ("bayes", "dbn")]


def random_posterior(key):
    x = 3.0 * jax.random.normal(key, (SPACE.n_classes,))
    return x - logsumexp(x)


def test_mix_is_eq_11_and_12():
    keys = jax.random.split(jax.random.PRNGKey(0))
    p, q = (random_posterior(k) for k in keys)
    for alpha in (0.0, 0.3, 1.0):
        expected = alpha * np.exp(p) + (1 - alpha) * np.exp(q)
        np.testing.assert_allclose(np.exp(mix(alpha, p, q)), expected, rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("zeros", [False, True], ids=["positive", "with zeros"])
def test_mix_prior_is_eq_11_over_the_classes(alpha, zeros):
    """Through the hierarchy as over the classes, where the class prior rules out an angle and
    some positions, and the prediction every angle but a few."""
    rng = np.random.default_rng(2)
    angles, positions = rng.dirichlet(np.ones(72)), rng.dirichlet(np.ones(18), size=72)
    log_predict = np.log(rng.dirichlet(np.ones(72))).astype(np.float32)
    if zeros:
        angles[5], positions[:, 3] = 0.0, 0.0
        log_predict[10:] = -np.inf
        log_predict[:10] -= logsumexp(log_predict[:10])
    for class_prior in (ClassPrior(), ClassPrior(angles / angles.sum(),
                        positions / positions.sum(-1, keepdims=True)).check(SPACE)):  # fmt: skip
        log_prior, log_angles = mix_prior(alpha, log_predict, class_prior, SPACE)
        expected = mix(alpha, uniform_positions(log_predict, SPACE), class_prior.log_prior(SPACE))
        np.testing.assert_allclose(np.exp(log_prior), np.exp(expected), rtol=1e-5, atol=1e-12)
        np.testing.assert_allclose(log_angles, log_angle_marginal(expected, SPACE), rtol=1e-5)
        assert not np.isnan(log_prior).any()


def conclude_sequence(strategy, posteriors):
    """Each decision concluded on the evidence whose posterior is the next of ``posteriors``."""
    state = strategy.init(SPACE)
    out = []
    for posterior in posteriors:
        prior, state = strategy.prior(state, SPACE)
        decision, next_state, adaptation = strategy.conclude(state, evidence.init(posterior),
                                                             SPACE)  # fmt: skip
        out.append((prior, decision, state, adaptation))
        state = next_state
    return out


def assert_marginals(got, expected):
    for g, e in zip(got, expected, strict=True):  # positions, then angles
        np.testing.assert_allclose(g, e, atol=1e-6)


def random_class_prior(seed):
    rng = np.random.default_rng(seed)
    return ClassPrior(rng.dirichlet(np.ones(72)), rng.dirichlet(np.ones(18), size=72)).check(SPACE)


@pytest.mark.parametrize("class_prior", [None, random_class_prior(4)], ids=["flat", "given"])
@pytest.mark.parametrize("name", ["weighted_prior", "weighted_posterior"])
def test_weighted_strategies_apply_eq_11_or_12_with_their_alpha(name, class_prior):
    strategy = strategy_named(name, "bayes", "dbn", class_prior)
    posteriors = [random_posterior(k) for k in jax.random.split(jax.random.PRNGKey(1), 5)]
    steps = conclude_sequence(strategy, posteriors)
    flat = SPACE.log_prior() if class_prior is None else class_prior.log_prior(SPACE)
    for t, (prior, decision, state, adaptation) in enumerate(steps):
        if t < 2:  # no prediction before Delta is learnt from a pair of decisions
            np.testing.assert_allclose(prior, flat)
            assert_marginals(decision, marginals(posteriors[t]))
            assert np.isnan(adaptation.alpha) and int(adaptation.predicted_angle) == -1
            continue
        shifts = strategy.forward.shift_probs(state.forward)
        last = log_angle_marginal(posteriors[t - 1], SPACE)
        prediction = uniform_positions(predict(last, shifts), SPACE)
        alpha = float(adaptation.alpha)
        assert 0 <= alpha <= 1
        if name == "weighted_prior":
            assert alpha == pytest.approx(float(state.confidence.alpha))
            np.testing.assert_allclose(prior, mix(alpha, prediction, flat), atol=1e-5)
            assert_marginals(decision, marginals(posteriors[t]))
        else:  # the marginals of Eq. 12's mixture over the classes
            np.testing.assert_allclose(prior, flat)
            expected = marginals(mix(alpha, prediction, posteriors[t]))
            assert_marginals(decision, expected)


def test_active_perception_starts_every_decision_from_the_class_prior(fitted):
    """A prior with all its mass on the true angle: every decision finds it, even on one tap
    over air, where the flat prior errs."""
    likelihood, params, environment = fitted
    angles = np.full(6, 90.0)
    sure = np.zeros(72)
    sure[18] = 1.0  # 90 deg
    errors = {}
    for name, class_prior in [("flat", None), ("sure", ClassPrior(sure).check(SPACE))]:
        strategy = strategy_named("active", class_prior=class_prior)
        np.testing.assert_allclose(strategy.prior((), SPACE)[0], SPACE.log_prior(
            None if class_prior is None else sure))  # fmt: skip
        record = follow_edges(jax.random.PRNGKey(0), 0.0, angles,
                              observe=environment.observer(likelihood, params), strategy=strategy,
                              classes=SPACE, max_taps=50, u_fix=9, start_offset_mm=8.5)  # fmt: skip
        errors[name] = np.asarray(record.angle_class) != np.asarray(record.true_angle_class)
    assert not errors["sure"].any() and errors["flat"].any()


def test_strategy_named():
    assert strategy_named("active") == Active()
    made = strategy_named("weighted_posterior", "bayes", "dbn")
    assert isinstance(made, Weighted) and made.weigh == "posterior"
    assert (made.forward.name, made.confidence.name) == ("bayes", "dbn")
    with pytest.raises(ValueError, match="unknown strategy 'greedy'"):
        strategy_named("greedy")
    with pytest.raises(ValueError, match="unknown forward model"):
        strategy_named("active", forward="oracle")
    with pytest.raises(ValueError, match="weigh must be"):
        Weighted("odd", "both").init(SPACE)


_TRAVERSALS = {}


def traverse(fitted, strategy, angles_deg, threshold, n_runs, seed=0):
    """``n_runs`` runs of `follow_edges` over ``angles_deg`` ``[n_runs, n_decisions]``, compiled
    once per strategy (the threshold is traced)."""
    if (id(fitted), strategy) not in _TRAVERSALS:
        likelihood, params, environment = fitted
        run = partial(follow_edges, observe=environment.observer(likelihood, params),
                      strategy=strategy, classes=SPACE, max_taps=50, u_fix=9)  # fmt: skip
        _TRAVERSALS[id(fitted), strategy] = jax.jit(jax.vmap(run, in_axes=(0, None, 0)))
    keys = jax.random.split(jax.random.PRNGKey(seed), n_runs)
    return _TRAVERSALS[id(fitted), strategy](keys, threshold, angles_deg)


@pytest.mark.parametrize("forward", ["paper", "bayes"])
@pytest.mark.parametrize("k", [1, 3])
def test_delta_learns_a_constant_turn_within_10_decisions(fitted, forward, k):
    start = jax.random.randint(jax.random.PRNGKey(k), (6, 1), 0, 72) * 5.0
    angles = start + 5.0 * k * jnp.arange(16)  # class centres: a turn of exactly k classes
    records = traverse(fitted, strategy_named("weighted_prior", forward, "dbn"), angles, 0.99, 6)
    np.testing.assert_array_equal(records.delta[:, 10:], k)
    assert float(jnp.nanmean(records.prediction_correct[:, 10:])) > 0.9


@pytest.fixture(scope="module")
def random_jumps():
    """Angles that jump at random between decisions, continuous, 12 runs of 24 decisions."""
    return jax.random.uniform(jax.random.PRNGKey(7), (12, 24), maxval=360.0)


@pytest.mark.parametrize(("forward", "confidence"), COMBINATIONS[1:])
@pytest.mark.parametrize("threshold", [0.5, 0.99])
def test_wrong_predictions_lose_confidence_and_do_not_hurt(fitted, random_jumps, forward,
                                                           confidence, threshold):  # fmt: skip
    def run_errors(strategy):  # mean angle error of each run
        r = traverse(fitted, strategy, random_jumps, threshold, 12)
        errors = SPACE.class_errors(r.angle_class, r.position_class, r.true_angle_class,
                                    r.true_position_class)[0]  # fmt: skip
        return np.asarray(errors).mean(-1), np.asarray(r.alpha[:, 2:])

    baseline, _ = run_errors(Active())
    for name in ("weighted_prior", "weighted_posterior"):
        errors, alpha = run_errors(strategy_named(name, forward, confidence))
        assert ((alpha >= 0) & (alpha <= 1)).all()
        assert alpha[:, -8:].mean() < 0.15, (name, alpha.mean(0))
        noise = np.sqrt((errors.var(ddof=1) + baseline.var(ddof=1)) / len(errors))
        assert errors.mean() - baseline.mean() <= 3 * noise, (name, errors, baseline)


def test_the_papers_confidence_with_pig_measures_sharpness_not_accuracy(fitted, random_jumps):
    """Eq. 19-22 with Eq. 18's argmax: on random jumps the predictions are sharp and wrong,
    yet alpha tends to their peak (about the threshold), not to 0 (docs/method.md)."""
    records = traverse(fitted, strategy_named("weighted_posterior", "paper", "paper"),
                       random_jumps, 0.99, 12)  # fmt: skip
    assert float(jnp.nanmean(records.prediction_correct)) < 0.1
    assert float(records.alpha[:, -8:].mean()) > 0.7
