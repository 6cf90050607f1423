"""Bayesian comparison of strategies: a numpyro model of errors by group, NUTS, ArviZ.

Errors are non-negative, right-skewed and often exactly 0 (a decision in the right class), so
the model is a hurdle log-normal: in group ``g`` an observation is non-zero with probability
``pi_g`` and then log-normal(``mu_g``, ``sigma_g``), all three per group (the groups' spreads
differ). A group's mean error is ``pi_g exp(mu_g + sigma_g^2 / 2)``; the comparison is about
differences of these means. Log-normal rather than gamma: run-mean errors spread
multiplicatively over orders of magnitude between thresholds, which a log scale fits.

Priors are weakly informative on the data's own scale: ``pi ~ Beta(1, 1)``,
``mu ~ Normal(m, 2 s)``, ``sigma ~ HalfNormal(2 s)``, with ``m``, ``s`` the mean and standard
deviation of the log of the non-zero values.
"""

from __future__ import annotations

import itertools
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pandas as pd
import xarray as xr
from numpyro.infer import MCMC, NUTS

from palpate.analysis.statistics import group_values, observations

__all__ = ["ROPES", "Comparison", "compare_groups", "error_model", "import_arviz"]

ROPES = {"angle_error_deg": 0.5, "position_error_mm": 0.1}
"""Default regions of practical equivalence (half-widths): a tenth of a class, 5 deg and 1 mm."""


def import_arviz():
    """ArviZ, imported without the FutureWarning with which 0.x announces its 1.0 refactor."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz

    return arviz


def error_model(group, y, n_groups: int, log_centre: float, log_scale: float):
    """The hurdle log-normal model of non-negative errors ``y`` ``[n]`` in groups ``group``
    ``[n]`` (integers below ``n_groups``)."""
    with numpyro.plate("groups", n_groups):
        pi = numpyro.sample("pi", dist.Beta(1.0, 1.0))
        mu = numpyro.sample("mu", dist.Normal(log_centre, 2.0 * log_scale))
        sigma = numpyro.sample("sigma", dist.HalfNormal(2.0 * log_scale))
    numpyro.deterministic("mean", pi * jnp.exp(mu + sigma**2 / 2))
    positive = y > 0
    with numpyro.plate("data", y.shape[0]):
        numpyro.sample("nonzero", dist.Bernoulli(pi[group]), obs=positive.astype(jnp.float32))
        with numpyro.handlers.mask(mask=positive):
            numpyro.sample("y", dist.LogNormal(mu[group], sigma[group]),
                           obs=jnp.where(positive, y, 1.0))  # fmt: skip


class Comparison(NamedTuple):
    """A Bayesian comparison of groups.

    Attributes:
        idata: ArviZ InferenceData; its posterior holds ``pi``, ``mu``, ``sigma``, ``mean`` (dim
            ``group``) and ``difference`` (dim ``pair``: the second group's mean minus the
            first's).
        differences: one row per pair: posterior mean, 94 % HDI, the ROPE half-width,
            ``p_rope`` (the posterior mass inside it) and ``p_better`` (that the first group's
            mean error is smaller than the second's).
        diagnostics: r_hat and effective sample sizes of every parameter.
        converged: every r_hat below 1.01 and every bulk and tail ESS at least 400.
    """

    idata: object
    differences: pd.DataFrame
    diagnostics: pd.DataFrame
    converged: bool


def compare_groups(data, value: str, group: str = "strategy", *, key=None, rope=None,
                   num_warmup: int = 500, num_samples: int = 1000, num_chains: int = 2,
                   hdi_prob: float = 0.94, progress: bool = False) -> Comparison:  # fmt: skip
    """Fit `error_model` to ``value`` by ``group`` with NUTS and compare every pair of groups.

    Args:
        data: a tidy DataFrame or results Dataset (see `palpate.analysis.statistics`).
        key: PRNG key (default ``PRNGKey(0)``).
        rope: ROPE half-width in the value's unit (default: `ROPES`, required for other values).

    Returns:
        a `Comparison`. Check ``converged``: the report says so when it is false.
    """
    frame = observations(data, value, group)
    if (frame[value] < 0).any():
        raise ValueError(f"{value} must be non-negative for the error model")
    rope = ROPES.get(value) if rope is None else rope
    if rope is None:
        raise ValueError(f"no default ROPE for {value!r}; pass rope=")
    samples = group_values(frame, value, group)
    names = list(samples)
    index = np.concatenate([np.full(len(v), i) for i, v in enumerate(samples.values())])
    y = np.concatenate(list(samples.values()))
    logs = np.log(y[y > 0])
    centre = float(logs.mean()) if logs.size else 0.0
    scale = float(logs.std()) if logs.size > 1 and logs.std() > 0 else 1.0
    mcmc = MCMC(NUTS(error_model), num_warmup=num_warmup, num_samples=num_samples,
                num_chains=num_chains, chain_method="sequential",
                progress_bar=progress)  # fmt: skip
    mcmc.run(jax.random.PRNGKey(0) if key is None else key, jnp.asarray(index),
             jnp.asarray(y, jnp.float32), len(names), centre, scale)  # fmt: skip
    az = import_arviz()
    idata = az.from_numpyro(mcmc, coords={"group": names},
                            dims={"pi": ["group"], "mu": ["group"], "sigma": ["group"],
                                  "mean": ["group"]})  # fmt: skip
    pairs = list(itertools.combinations(names, 2))
    mean = idata.posterior["mean"]
    difference = xr.concat([mean.sel(group=b, drop=True) - mean.sel(group=a, drop=True)
                            for a, b in pairs], "pair")  # fmt: skip
    idata.posterior["difference"] = difference.assign_coords(pair=[f"{b} - {a}" for a, b in pairs])
    rows = []
    for (a, b), label in zip(pairs, idata.posterior.pair.values, strict=True):
        draws = idata.posterior["difference"].sel(pair=label).values.ravel()
        low, high = az.hdi(draws, hdi_prob=hdi_prob)
        rows.append({"a": a, "b": b, "difference": float(draws.mean()), "hdi_low": float(low),
                     "hdi_high": float(high), "rope": rope,
                     "p_rope": float(np.mean(np.abs(draws) < rope)),
                     "p_better": float(np.mean(draws > 0))})  # fmt: skip
    summary = az.summary(idata, var_names=["pi", "mu", "sigma"], kind="diagnostics")
    diagnostics = summary[["r_hat", "ess_bulk", "ess_tail"]]
    converged = bool((diagnostics.r_hat < 1.01).all() and (diagnostics.ess_bulk >= 400).all()
                     and (diagnostics.ess_tail >= 400).all())  # fmt: skip
    return Comparison(idata, pd.DataFrame(rows), diagnostics, converged)
