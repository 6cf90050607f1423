"""Declarative numpyro models: the specification of the probabilistic model."""

from palpate.models.classes import ClassSpace
from palpate.models.enumeration import enumerate_log_joint, enumerate_posterior, posterior_gap
from palpate.models.gaussian import GaussianLikelihood, MixtureLikelihood
from palpate.models.histogram import HistogramLikelihood
from palpate.models.likelihood import Likelihood, TapLikelihood
from palpate.registry import Registry

__all__ = [
    "LIKELIHOODS",
    "ClassSpace",
    "GaussianLikelihood",
    "HistogramLikelihood",
    "Likelihood",
    "MixtureLikelihood",
    "TapLikelihood",
    "enumerate_log_joint",
    "enumerate_posterior",
    "likelihood_named",
    "posterior_gap",
]

LIKELIHOODS = Registry("likelihood", {
    "histogram": HistogramLikelihood,
    "gaussian": GaussianLikelihood,
    "gaussian-full": lambda: GaussianLikelihood(covariance="full"),
    "mixture": MixtureLikelihood,
})  # fmt: skip


def likelihood_named(name: str) -> Likelihood:
    """A likelihood with default settings by name: one of `LIKELIHOODS`."""
    return LIKELIHOODS.make(name)
