"""Checks a modeller puts in their own tests: a likelihood's fast path against exact enumeration
of its numpyro program (palpate's own likelihoods are tested with them too); and a reference
`EmissionLikelihood`, the diagonal Gaussian written as its emission alone."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
from numpyro.ops.indexing import Vindex

from palpate.inference import decide
from palpate.models.classes import ClassSpace
from palpate.models.emission import EmissionLikelihood
from palpate.models.enumeration import enumerate_posterior
from palpate.models.gaussian import GaussianLikelihood
from palpate.models.likelihood import check_taps

__all__ = ["DiagonalGaussianEmission", "check_likelihood"]


def check_likelihood(likelihood, params, taps, moves=None, *, classes: ClassSpace = ClassSpace(),
                     atol: float = 1e-5, **model_kwargs) -> float:  # fmt: skip
    """Assert that the filter fed ``likelihood.log_likelihood`` reaches the posterior that exact
    enumeration of ``likelihood.model`` gives, to ``atol`` in probability.

    Args:
        taps: ``[n_taps, 100, 12]`` (or one tap ``[100, 12]``), taken in turn.
        moves: integer ``[n_taps]``, position classes moved just before each tap (None: none).
        model_kwargs: passed to the program too, e.g. ``angle_probs`` and ``position_probs``.

    Returns:
        the largest absolute difference of the two posteriors' probabilities.

    Raises:
        AssertionError naming the likelihood where the fast path's shape is wrong, it gives NaN
        or ``+inf``, or the posteriors differ by more than ``atol``.
    """
    taps = check_taps(taps)
    taps = taps[None] if np.ndim(taps) == 2 else taps
    name = getattr(likelihood, "name", type(likelihood).__name__)
    likelihood.check_params(params, classes)
    log_liks = np.asarray(likelihood.log_likelihood(params, taps))
    expected = (len(taps), classes.n_classes)
    assert log_liks.shape == expected, (
        f"{name}: log_likelihood of {len(taps)} taps has shape {log_liks.shape}, not {expected}"
    )
    assert not (np.isnan(log_liks).any() or np.isposinf(log_liks).any()), (
        f"{name}: log_likelihood gives NaN or +inf"
    )
    exact = np.exp(np.asarray(enumerate_posterior(
        likelihood, params, taps, moves=moves, classes=classes, **model_kwargs)))  # fmt: skip
    log_prior = classes.log_prior(model_kwargs.get("angle_probs"),
                                  model_kwargs.get("position_probs"))  # fmt: skip
    fast = decide(log_prior, log_liks, 1.0, moves=moves, classes=classes).log_posterior
    gap = float(np.abs(np.exp(np.asarray(fast)) - exact).max())
    assert gap <= atol, (
        f"{name}: the fast log_likelihood's posterior differs from enumeration of its program "
        f"by {gap:.3g} (> {atol:g})"
    )
    return gap


class DiagonalGaussianEmission(EmissionLikelihood):
    """`GaussianLikelihood`'s diagonal Gaussian (its fit, ``variance_floor`` 1), written as an
    emission: the derived fast path's reference against the hand-written one."""

    def fit(self, train, classes: ClassSpace = ClassSpace()) -> dict:
        params = GaussianLikelihood().fit(train, classes)
        variance = 1.0 / jnp.diagonal(params.precision, axis1=-2, axis2=-1)
        return {"loc": params.loc, "scale": jnp.sqrt(variance)}

    def emission(self, params, angle, position):
        loc, scale = (Vindex(params[key])[angle, position] for key in ("loc", "scale"))
        return dist.Normal(loc, scale).to_event(1)
