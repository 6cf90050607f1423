"""Declarative numpyro models: the specification of the probabilistic model."""

from palpate.models.classes import ClassPrior, ClassSpace
from palpate.models.emission import EmissionLikelihood
from palpate.models.enumeration import enumerate_log_joint, enumerate_posterior, posterior_gap
from palpate.models.gaussian import GaussianLikelihood, MixtureLikelihood
from palpate.models.histogram import HistogramLikelihood
from palpate.models.likelihood import Likelihood, TapLikelihood, check_likelihood_object
from palpate.registry import Registry

__all__ = [
    "LIKELIHOODS",
    "ClassPrior",
    "ClassSpace",
    "EmissionLikelihood",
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
}, group="palpate.likelihoods", check=check_likelihood_object)  # fmt: skip


def likelihood_named(name: str) -> Likelihood:
    """A likelihood with default settings by name: one of `LIKELIHOODS`, a plug-in installed in
    the entry-point group ``palpate.likelihoods``, or ``module:Name`` of any importable
    likelihood class (or function making one)."""
    return LIKELIHOODS.make(name)
