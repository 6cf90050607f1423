"""Perception strategies: where a decision's prior comes from, and what it decides on.

A strategy carries its own state from one decision to the next (a pytree in the experiments'
scan carry): `init` makes it; `prior` gives the log prior a decision starts from; `conclude`
turns the evidence at the threshold (`palpate.inference.EvidenceState`) into the marginals the
decision is taken on (its MAP classes, Eq. 8-9, are theirs), and says how it adapted
(`Adaptation`). Both return the updated state.

- `Active`, active Bayesian perception (the paper's Figure 4A): the class prior every time
  (flat, as in the paper, unless a `ClassPrior` is given).
- `Weighted`, the adaptive strategies (Figures 4B-C): the forward model's prediction mixed with
  the class prior (Eq. 11, ``weighted_prior``) or with the posterior (Eq. 12,
  ``weighted_posterior``), weighted by the confidence alpha.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from palpate.adaptation.confidence import ConfidenceState, PaperConfidence, confidence_named
from palpate.adaptation.forward import (
    ForwardState,
    PigForward,
    forward_named,
    predict,
    signed_shift,
)
from palpate.inference import evidence
from palpate.inference.evidence import EvidenceState
from palpate.inference.filtering import argmax, log_angle_marginal
from palpate.models.classes import ClassPrior, ClassSpace
from palpate.registry import Registry
from palpate.types import Array, Float, Int, Scalar

__all__ = [
    "STRATEGIES",
    "Active",
    "Adaptation",
    "Marginals",
    "Strategy",
    "Weighted",
    "WeightedState",
    "mix",
    "mix_prior",
    "strategy_named",
]


class Adaptation(NamedTuple):
    """How a strategy adapted one decision (NaN and -1 where it made no prediction).

    Attributes:
        delta: the forward model's shift Delta, signed angle classes.
        alpha: the confidence the prediction was weighted with.
        predicted_angle: the prediction's most probable angle class ``v*``.
    """

    delta: Float[Array, ""]
    alpha: Float[Array, ""]
    predicted_angle: Int[Array, ""]


NO_ADAPTATION = Adaptation(np.float32(np.nan), np.float32(np.nan), np.int32(-1))


class Marginals(NamedTuple):
    """What a decision is taken on: position ``[n_positions]`` and angle ``[n_angles]``
    probabilities (Eq. 6-7) of the classes where the sensor is."""

    position: Float[Array, " n_positions"]
    angle: Float[Array, " n_angles"]


class Strategy(Protocol):
    name: str

    def init(self, classes: ClassSpace) -> Any: ...

    def prior(self, state, classes: ClassSpace) -> tuple[Float[Array, " n_classes"], Any]:
        """``(log prior [n_classes], state)`` at the start of a decision."""
        ...

    def conclude(self, state, evidence: EvidenceState, classes: ClassSpace
                 ) -> tuple[Marginals, Any, Adaptation]:  # fmt: skip
        """``(the Marginals to decide on, next state, Adaptation)`` of a decision's evidence
        (its posterior: `palpate.inference.evidence.posterior` and the functions beside)."""
        ...


class Active(NamedTuple):
    """Active Bayesian perception: the class prior for every decision, no memory (the paper's
    is flat, Eq. 2; ``class_prior`` may be any `ClassPrior`)."""

    name: str = "active"
    class_prior: ClassPrior = ClassPrior()

    def init(self, classes: ClassSpace):
        return ()

    def prior(self, state, classes: ClassSpace):
        return self.class_prior.log_prior(classes), state

    def conclude(self, state, e: EvidenceState, classes: ClassSpace):
        return Marginals(*evidence.posterior_marginals(e, classes)), state, NO_ADAPTATION


def mix(alpha: Scalar, log_p: Float[Array, "*n"], log_q: Float[Array, "*n"]) -> Float[Array, "*n"]:
    """``log(alpha p + (1 - alpha) q)`` of log-probabilities: Eq. 11 (and Eq. 12 over the
    classes; `Weighted` mixes its marginals)."""
    return jnp.logaddexp(jnp.log(alpha) + log_p, jnp.log1p(-alpha) + log_q)


def mix_prior(alpha: Scalar, log_predict: Float[Array, " n_angles"], class_prior: ClassPrior,
              classes: ClassSpace
              ) -> tuple[Float[Array, " n_classes"], Float[Array, " n_angles"]]:  # fmt: skip
    """Eq. 11, ``alpha P_predict + (1 - alpha) P_prior``, the prediction's positions uniform
    (`palpate.adaptation.uniform_positions`), through the class hierarchy: the angles mixed
    (`mix`), then each angle's positions, the uniform ones weighed by the prediction's share of
    the angle. One logarithm a class, none where the class prior's positions are uniform too.

    Returns:
        ``(log prior [n_classes], its angle log-marginal [n_angles])``.
    """
    angle_probs, position_probs = classes.prior_tables(class_prior.angle_probs,
                                                       class_prior.position_probs)  # fmt: skip
    log_angles = mix(alpha, log_predict, jnp.log(angle_probs))
    if class_prior.position_probs is None:
        log_positions = jnp.full(position_probs.shape, -jnp.log(classes.n_positions))
    else:  # an angle neither puts weight on has no share
        share = jnp.exp(jnp.log(alpha) + log_predict - log_angles)
        share = jnp.where(log_angles > -jnp.inf, share, 0.0)[:, None]
        log_positions = jnp.log(share / classes.n_positions + (1 - share) * position_probs)
    return (log_angles[:, None] + log_positions).reshape(-1), log_angles


def _select(when, new, old):
    return jax.tree.map(lambda a, b: jnp.where(when, a, b), new, old)


class WeightedState(NamedTuple):
    """Angle beliefs ``[n_angles]`` only: the forward model and the confidence see no more.

    Attributes:
    log_posterior: the last decision's posterior angles (what was perceived).
    log_predict, log_prior: the current decision's predicted angles and its prior's.
    forward: the forward model's `ForwardState`; confidence: its `ConfidenceState`.
    decisions: decisions concluded so far.
    """

    log_posterior: jnp.ndarray
    log_predict: jnp.ndarray
    log_prior: jnp.ndarray
    forward: ForwardState
    confidence: ConfidenceState
    decisions: jnp.ndarray


class Weighted(NamedTuple):
    """An adaptive weighted strategy.

    The forward model predicts each decision's angle from the last one's posterior (Eq. 13,
    `palpate.adaptation.predict`). It needs one pair of decisions to learn Delta from, so it
    predicts from the third decision on. The posterior the perception reached, not the mixture
    decided on, is what the forward model learns from, predicts from and the confidence
    assesses: Eq. 12's mixture feeding the next prediction would compound predictions with
    predictions. Both weigh with the confidence from the decisions before: updating it with the
    decision's own taps first would let Eq. 12 count them twice.

    Attributes:
        name: ``weighted_prior`` or ``weighted_posterior``.
        weigh: ``prior`` (Eq. 11) or ``posterior`` (Eq. 12).
        forward: a learner of Delta from `palpate.adaptation.forward`.
        confidence: a confidence from `palpate.adaptation.confidence`.
        class_prior: the `ClassPrior` the prediction is mixed with (Eq. 11) and the first
            decisions start from; the paper's is flat.
    """

    name: str
    weigh: str
    forward: Any = PigForward()
    confidence: Any = PaperConfidence()
    class_prior: ClassPrior = ClassPrior()

    def init(self, classes: ClassSpace) -> WeightedState:
        if self.weigh not in ("prior", "posterior"):
            raise ValueError(f"weigh must be 'prior' or 'posterior', got {self.weigh!r}")
        base = log_angle_marginal(self.class_prior.log_prior(classes), classes)
        return WeightedState(base, base, base, self.forward.init(classes),
                             self.confidence.init(), jnp.zeros((), jnp.int32))  # fmt: skip

    def prior(self, state: WeightedState, classes: ClassSpace):
        log_predict = predict(state.log_posterior, self.forward.shift_probs(state.forward))
        if self.weigh == "prior":
            alpha = jnp.where(state.decisions >= 2, state.confidence.alpha, 0.0)
            log_prior, started = mix_prior(alpha, log_predict, self.class_prior, classes)
        else:
            log_prior = self.class_prior.log_prior(classes)
            started = log_angle_marginal(log_prior, classes)
        return log_prior, state._replace(log_predict=log_predict, log_prior=started)

    def conclude(self, state: WeightedState, e: EvidenceState, classes: ClassSpace):
        ready = state.decisions >= 2
        predicted, perceived = state.log_predict, evidence.posterior_log_angles(e)
        assessed = self.confidence.assess(state.confidence, predicted, state.log_prior, perceived)
        alpha = jnp.where(ready, state.confidence.alpha, 0.0)
        decision = Marginals(*evidence.posterior_marginals(e, classes))
        if self.weigh == "posterior":  # Eq. 12's marginals: the prediction's positions uniform
            decision = Marginals(
                alpha / classes.n_positions + (1 - alpha) * decision.position,
                alpha * jnp.exp(predicted) + (1 - alpha) * decision.angle,
            )
        learnt = self.forward.learn(state.forward, state.log_posterior, perceived)
        next_state = state._replace(
            log_posterior=perceived,
            forward=_select(state.decisions >= 1, learnt, state.forward),
            confidence=_select(ready, assessed, state.confidence),
            decisions=state.decisions + 1,
        )
        delta = signed_shift(self.forward.delta(state.forward), classes.n_angles)
        record = Adaptation(
            jnp.where(ready, delta, jnp.nan).astype(jnp.float32),
            jnp.where(ready, alpha, jnp.nan).astype(jnp.float32),
            jnp.where(ready, argmax(predicted), -1).astype(jnp.int32),
        )
        return decision, next_state, record


STRATEGIES = Registry("strategy", {
    "active": lambda forward, confidence: Active(),
    "weighted_prior": partial(Weighted, "weighted_prior", "prior"),
    "weighted_posterior": partial(Weighted, "weighted_posterior", "posterior"),
})  # fmt: skip
"""Strategies by name, each a factory of ``(forward, confidence)`` (what the adaptive ones learn
Delta with and weigh it by; active perception uses neither)."""


def strategy_named(name: str, forward: str = "paper", confidence: str = "paper",
                   class_prior: ClassPrior | None = None) -> Strategy:  # fmt: skip
    """A strategy by name, one of `STRATEGIES`; the adaptive ones learn Delta with the
    ``forward`` learner (``paper`` or ``bayes``) and weigh it by the ``confidence`` (``paper`` or
    ``dbn``); every decision's prior starts from ``class_prior`` (None: flat)."""
    make = STRATEGIES[name]  # the strategy's name is checked first
    strategy = make(forward_named(forward), confidence_named(confidence))
    return strategy if class_prior is None else strategy._replace(class_prior=class_prior)
