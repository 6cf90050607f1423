"""The confidence alpha in the forward model's predictions (section 3.5.4), two ways.

Both assess a prediction once the threshold is crossed, from angle beliefs ``[L]``
(log-probabilities): the prediction, the prior the decision started from and the posterior it
reached. `assess` returns the state, whose ``alpha`` is the confidence for the next prediction.

- `PaperConfidence`: Eq. 19-22 as written.
- `DbnConfidence`: a two-state hidden Markov model of whether the forward model's predictions
  come true, the numpyro program `DbnConfidence.model`, filtered exactly by
  `DbnConfidence.assess`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist
from jax.scipy.special import logsumexp
from numpyro.contrib.funsor import markov

from palpate.inference.filtering import argmax
from palpate.registry import Registry
from palpate.types import Array, Float, Int

Angles = Float[Array, "*batch n_angles"]
"""Log-probabilities over the angle classes."""

__all__ = [
    "CONFIDENCES",
    "ConfidenceState",
    "DbnConfidence",
    "PaperConfidence",
    "angle_evidence",
    "confidence_named",
]


class ConfidenceState(NamedTuple):
    """Attributes:
    alpha: the confidence for the next prediction, in [0, 1].
    count: predictions assessed so far (tau).
    """

    alpha: Float[Array, ""]
    count: Int[Array, ""]


def _state(alpha):
    return ConfidenceState(jnp.asarray(alpha, jnp.float32), jnp.zeros((), jnp.int32))


class PaperConfidence(NamedTuple):
    """Eq. 19-22: ``xi = (tau-1)/tau P_predict + 1/tau posterior`` (Eq. 20), ``H = eta xi``
    (Eq. 19), ``v* = argmax P_predict`` (Eq. 22) and the running mean
    ``alpha_tau = (tau-1)/tau alpha_tau-1 + 1/tau H(v*)`` (Eq. 21).

    As tau grows H tends to P_predict, so alpha tends to the mean peak of the predictions: how
    sharp they are, more than whether they come true (docs/method.md measures it).
    """

    name: str = "paper"

    def init(self) -> ConfidenceState:
        return _state(0.0)

    def assess(self, state: ConfidenceState, log_predict: Angles, log_prior: Angles,
               log_posterior: Angles) -> ConfidenceState:  # fmt: skip
        """The confidence after a decision whose prediction was ``log_predict``, from
        ``log_prior`` (the decision's) to ``log_posterior``, angle log-probabilities."""
        del log_prior  # Eq. 20 compares the prediction with the posterior alone
        tau = state.count + 1.0
        xi = (tau - 1) / tau * jnp.exp(log_predict) + jnp.exp(log_posterior) / tau
        h = xi / xi.sum()
        alpha = (tau - 1) / tau * state.alpha + h[argmax(log_predict)] / tau
        return ConfidenceState(alpha, state.count + 1)


def angle_evidence(log_prior: Angles, log_posterior: Angles) -> Angles:
    """What a decision's taps say about its angle, ``log P(z | v)`` up to a constant: the
    posterior over the prior it started from (``-inf`` where the prior ruled an angle out)."""
    return jnp.where(jnp.isneginf(log_prior), -jnp.inf, log_posterior - log_prior)


class DbnConfidence(NamedTuple):
    """A dynamic Bayesian network over whether the forward model's predictions come true.

    ``r_tau`` in {unreliable, reliable} is a Markov chain that starts reliable with probability
    ``initial`` and, with probability ``renew`` a decision, is drawn afresh from that prior. If
    ``r_tau`` is reliable the decision's true angle is the prediction's most probable angle
    ``v*`` with probability ``hit`` (uniform otherwise); if not, it is uniform. The decision's
    taps are its evidence (`angle_evidence`). alpha is ``P(r_tau+1 = reliable | taps so far)``:
    the belief that the forward model's next prediction comes true. A diffuse prediction cannot
    earn it, and without evidence it relaxes to ``initial``: a forward model must earn trust.
    """

    name: str = "dbn"
    renew: float = 0.02
    initial: float = 0.1
    hit: float = 0.9

    def init(self) -> ConfidenceState:
        return _state(self.initial)

    def angle_given_reliable(self, log_predict: Angles) -> Angles:
        """``log P(true angle | reliable)`` ``[..., L]``: ``hit`` on ``v*``, the rest uniform."""
        n = log_predict.shape[-1]
        top = jax.nn.one_hot(argmax(log_predict), n)
        return jnp.log(self.hit * top + (1 - self.hit) / n)

    def evidence(self, log_predict: Angles, log_prior: Angles, log_posterior: Angles
                 ) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"]]:  # fmt: skip
        """``log p(z | reliable)``, ``log p(z | unreliable)`` up to a shared constant."""
        log_evidence = angle_evidence(log_prior, log_posterior)
        reliable = logsumexp(self.angle_given_reliable(log_predict) + log_evidence)
        unreliable = logsumexp(log_evidence) - jnp.log(log_evidence.shape[-1])
        return reliable, unreliable

    def assess(self, state: ConfidenceState, log_predict: Angles, log_prior: Angles,
               log_posterior: Angles) -> ConfidenceState:  # fmt: skip
        reliable, unreliable = self.evidence(log_predict, log_prior, log_posterior)
        odds = jnp.log(state.alpha) + reliable - jnp.log1p(-state.alpha) - unreliable
        filtered = jnp.exp(-jnp.logaddexp(0.0, -odds))  # P(r_tau = reliable | taps)
        alpha = (1 - self.renew) * filtered + self.renew * self.initial
        return ConfidenceState(alpha, state.count + 1)

    def model(self, log_predicts: Float[Array, "T n_angles"],
              log_evidences: Float[Array, "T n_angles"]) -> None:  # fmt: skip
        """The network as a numpyro program over ``T`` decisions.

        Args:
            log_predicts: ``[T, L]`` the predictions' angle log-probabilities.
            log_evidences: ``[T, L]`` each decision's `angle_evidence` (zeros: no taps yet).
        """
        n_angles = log_predicts.shape[-1]
        prior = jnp.array([1 - self.initial, self.initial])
        switch = (1 - self.renew) * jnp.eye(2) + self.renew * prior
        given_reliable = self.angle_given_reliable(log_predicts)
        reliable = None
        for t in markov(range(log_predicts.shape[0])):
            probs = prior if t == 0 else switch[reliable]
            reliable = numpyro.sample(f"reliable_{t}", dist.Categorical(probs))
            logits = jnp.where(reliable[..., None] == 1, given_reliable[t], -jnp.log(n_angles))
            angle = numpyro.sample(f"angle_{t}", dist.Categorical(logits=logits))
            numpyro.factor(f"taps_{t}", log_evidences[t][angle])


CONFIDENCES = Registry("confidence", {"paper": PaperConfidence, "dbn": DbnConfidence})


def confidence_named(name: str):
    """A confidence with default settings by name: one of `CONFIDENCES`."""
    return CONFIDENCES.make(name)
