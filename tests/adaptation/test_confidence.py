import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.special import logsumexp
from numpyro import handlers
from numpyro.contrib.funsor import config_enumerate, enum, log_density

from palpate.adaptation import DbnConfidence, PaperConfidence, confidence_named
from palpate.adaptation.confidence import angle_evidence

L = 12


def random_beliefs(key, n, sharpness=3.0):
    """``n`` normalised log-beliefs over ``L`` angles."""
    logits = sharpness * jax.random.normal(key, (n, L))
    return logits - logsumexp(logits, -1, keepdims=True)


def run(confidence, predicts, priors, posteriors):
    state = confidence.init()
    alphas = []
    for p, q, r in zip(predicts, priors, posteriors, strict=True):
        state = confidence.assess(state, p, q, r)
        alphas.append(float(state.alpha))
    return np.array(alphas)


def test_paper_confidence_is_eq_19_to_22():
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    predicts, posteriors = random_beliefs(keys[0], 8), random_beliefs(keys[1], 8)
    priors = random_beliefs(keys[2], 8)  # Eq. 20 ignores the prior
    alphas = run(PaperConfidence(), predicts, priors, posteriors)
    alpha = 0.0
    for tau, (p, q) in enumerate(zip(np.exp(predicts), np.exp(posteriors), strict=True), 1):
        xi = (tau - 1) / tau * p + q / tau  # Eq. 20
        h = xi / xi.sum()  # Eq. 19
        alpha = (tau - 1) / tau * alpha + h[np.argmax(p)] / tau  # Eq. 21-22
        assert alphas[tau - 1] == pytest.approx(alpha, rel=1e-5)


def enumerated_alpha(confidence, predicts, evidences):
    """``P(r_T = reliable | evidence of decisions 0..T-1)`` by enumerating the numpyro program
    with a last, tapless decision T."""
    predicts = jnp.concatenate([predicts, jnp.zeros((1, L)) - jnp.log(L)])
    evidences = jnp.concatenate([evidences, jnp.zeros((1, L))])
    model = enum(config_enumerate(confidence.model), first_available_dim=-1)
    marginal, _ = log_density(model, (predicts, evidences), {}, {})
    last = f"reliable_{len(predicts) - 1}"
    conditioned = handlers.condition(confidence.model, {last: jnp.array(1)})
    joint, _ = log_density(enum(config_enumerate(conditioned), first_available_dim=-1),
                           (predicts, evidences), {}, {})  # fmt: skip
    return float(jnp.exp(joint - marginal))


@pytest.mark.parametrize("renew, initial, hit", [(0.02, 0.1, 0.9), (0.3, 0.6, 0.5)])
def test_dbn_filter_equals_enumeration_of_its_numpyro_model(renew, initial, hit):
    confidence = DbnConfidence(renew=renew, initial=initial, hit=hit)
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    predicts, priors, posteriors = (random_beliefs(k, 5) for k in keys)
    alphas = run(confidence, predicts, priors, posteriors)
    evidences = angle_evidence(priors, posteriors)
    for t in range(1, 6):
        expected = enumerated_alpha(confidence, predicts[:t], evidences[:t])
        assert alphas[t - 1] == pytest.approx(expected, abs=1e-5)


def test_dbn_confidence_falls_for_wrong_predictions_and_rises_for_right_ones():
    confidence = DbnConfidence()
    truth = jax.nn.one_hot(jnp.arange(20) % L, L)
    sharp = jnp.log(0.9 * truth + 0.1 / L)
    flat = jnp.full((20, L), -jnp.log(L))
    right = run(confidence, sharp, flat, sharp)
    wrong = run(confidence, jnp.roll(sharp, 3, axis=-1), flat, sharp)
    diffuse = run(confidence, jnp.full((20, L), -jnp.log(L)), flat, sharp)
    assert right[-1] > 0.9 and wrong[-1] < 0.1 and diffuse[-1] < 0.1
    silent = run(confidence, sharp, flat, flat)  # taps that say nothing: back to the prior
    np.testing.assert_allclose(silent[-1], confidence.initial, atol=1e-6)
    assert ((right >= 0) & (right <= 1)).all() and ((wrong >= 0) & (wrong <= 1)).all()


def test_evidence_is_independent_of_the_prior_the_decision_started_from():
    keys = jax.random.split(jax.random.PRNGKey(2), 2)
    log_lik, prior = random_beliefs(keys[0], 1)[0], random_beliefs(keys[1], 1)[0]
    posterior = prior + log_lik - logsumexp(prior + log_lik)
    evidence = angle_evidence(prior, posterior)
    np.testing.assert_allclose(evidence - evidence.max(), log_lik - log_lik.max(), atol=1e-5)


def test_confidence_named():
    assert isinstance(confidence_named("dbn"), DbnConfidence)
    with pytest.raises(ValueError, match="unknown confidence 'x'"):
        confidence_named("x")
