"""Exact enumeration of palpate's numpyro programs: the reference every fast path must match.

A modeller who writes a likelihood as a numpyro program (the class hierarchy's ``angle`` and
``position`` sites, then observations inside plates at dims -1 and -2) gets its exact posterior
here, by numpyro's parallel enumeration (funsor), and can check a fast ``log_likelihood`` against
it with `posterior_gap`.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp
from numpyro import handlers
from numpyro.contrib.funsor import config_enumerate, enum

from palpate.models.classes import ClassSpace

__all__ = ["enumerate_log_joint", "enumerate_posterior", "posterior_gap"]

N_PLATE_DIMS = 2  # the programs' plates: tap (dim -2) and sample (dim -1)
LATENT_SITES = {"angle", "position"}


def enumerate_log_joint(model, *args, **kwargs) -> jnp.ndarray:
    """``log p(class, observations)`` of a program at every class, by parallel enumeration.

    Returns:
        ``[n_classes]``, angle-major (index = angle * n_positions + position).
    """
    enumerated = enum(config_enumerate(model), first_available_dim=-N_PLATE_DIMS - 1)
    trace = handlers.trace(enumerated).get_trace(*args, **kwargs)
    latent = {name for name, site in trace.items()
              if site["type"] == "sample" and not site["is_observed"]}  # fmt: skip
    if latent != LATENT_SITES:
        raise ValueError(
            f"enumeration expects the latent sites {sorted(LATENT_SITES)}, got {sorted(latent)}"
        )
    total = 0.0
    for site in trace.values():
        if site["type"] != "sample":
            continue
        log_prob = site["fn"].log_prob(site["value"])
        if site["scale"] is not None:
            log_prob = log_prob * site["scale"]
        log_prob = jnp.reshape(log_prob, (1,) * (N_PLATE_DIMS + 2 - log_prob.ndim) + log_prob.shape)
        total = total + log_prob.sum(axis=tuple(range(-N_PLATE_DIMS, 0)))
    return total.T.reshape(-1)  # enumeration put position at dim -4, angle at dim -3


def enumerate_posterior(likelihood, params, taps, *, moves=None, **model_kwargs) -> jnp.ndarray:
    """Normalised log posterior ``[n_classes]`` of ``likelihood.model`` given taps
    ``[n_taps, 100, 12]``, by exact enumeration, over the class at the last tap (the frame the
    filter's belief is in): each initial class is carried through the moves, and a position past
    an end of the band counts as the end's class (`palpate.inference.fold_belief`)."""
    classes = model_kwargs.get("classes", ClassSpace())
    log_joint = enumerate_log_joint(likelihood.model, params, taps, moves=moves, **model_kwargs)
    log_joint = np.asarray(log_joint).reshape(classes.n_angles, classes.n_positions)
    total = 0 if moves is None else int(np.sum(moves))
    final = np.clip(np.arange(classes.n_positions) + total, 0, classes.n_positions - 1)
    carried = np.full_like(log_joint, -np.inf)
    for start, end in enumerate(final):
        carried[:, end] = np.logaddexp(carried[:, end], log_joint[:, start])
    carried = jnp.asarray(carried.reshape(-1))
    return carried - logsumexp(carried)


def posterior_gap(likelihood, params, taps, log_prior=None, **model_kwargs) -> float:
    """Largest absolute difference between the enumerated posterior and the fast path's, on one
    tap ``[100, 12]`` from ``log_prior`` (uniform if None)."""
    log_lik = likelihood.log_likelihood(params, taps)
    log_prior = jnp.zeros_like(log_lik) if log_prior is None else log_prior
    fast = log_prior + log_lik
    fast = jnp.exp(fast - logsumexp(fast))
    exact = jnp.exp(enumerate_posterior(likelihood, params, taps, **model_kwargs))
    return float(jnp.abs(fast - exact).max())
