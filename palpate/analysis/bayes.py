"""Bayesian comparison of strategies: run-mean errors paired by run, with a component for runs
that lose the contour; NUTS, ArviZ, posterior predictive checks and LOO.

The data are `palpate.analysis.statistics.run_means`, ``y[strategy, threshold, run]``: the runs,
the long axis, last and contiguous, so XLA's loops over them vectorise (with the three
strategies last a fit took 2.9 times as long). Every threshold has parameters of its own (one
program fits them all, independently):

- a run effect ``u[t, r] ~ Normal(0, tau_t)`` on the log of the error, shared by the strategies
  on that run (the runs are paired: the same start and the same noise key);
- a run is lost with probability ``lost[t, s]``: its mean error is then anywhere between 0 and
  the largest there can be (``high``: 180 deg, 17 mm), about ``lost_where[t, s]`` of the way
  (``high Beta(2 w, 2 (1 - w))``, as broad as a uniform; a strategy that loses its way may err
  near 180 deg, another near 60);
- otherwise it is 0 with probability ``zero[t, s]`` (every decision right), or Gamma with mean
  ``exp(log_mean[t, s] + u[t, r])`` and shape ``concentration[t, s]``.

A strategy's mean error at a threshold, over runs, is
``(1 - lost) (1 - zero) exp(log_mean + tau^2 / 2) + lost lost_where high``; the comparison is
about the differences of these means.

Priors, in the data's units and fixed before seeing them: ``log_mean ~ Normal(log typical, 2)``
(`TYPICAL`: 10 deg, 1 mm; within a factor e^4 either way), ``concentration ~ Gamma(2, 0.5)``,
``zero ~ Beta(1, 1)``, ``lost ~ Beta(1, 4)`` (a fifth of runs lost a priori, any fraction
possible), ``lost_where ~ Beta(1, 1)`` and ``tau ~ HalfNormal(1)`` (a run's factor on its
errors, mostly within e^2).

`CANDIDATES` are this model and two that each drop one part: the lost component (a model of the
bulk alone) and the run effect (unpaired). `compare_strategies` fits them all, compares them by
LOO, leaving out one run at a time (its strategies together, the run effect integrated out by
adaptive Gauss-Hermite quadrature), and reads the differences off the one LOO prefers, where
its posterior predictive checks pass.
"""

from __future__ import annotations

import itertools
import warnings
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pandas as pd
import scipy.special
import xarray as xr
from jax.flatten_util import ravel_pytree
from numpyro.distributions import constraints
from numpyro.infer import NUTS, Predictive
from numpyro.infer.util import unconstrain_fn
from tqdm.auto import tqdm

from palpate.analysis.statistics import run_means
from palpate.models.classes import ClassSpace

__all__ = [
    "CANDIDATES",
    "PPC_LEVEL",
    "ROPES",
    "TYPICAL",
    "Candidate",
    "Comparison",
    "MODEL",
    "ErrorDistribution",
    "chain_method",
    "compare_strategies",
    "error_model",
    "fit",
    "highest_errors",
    "import_arviz",
    "posterior_predictive_check",
    "run_log_likelihood",
    "starting_point",
]

ROPES = {"angle_error_deg": 0.5, "position_error_mm": 0.1}
"""Regions of practical equivalence (half-widths): a tenth of a class, 5 deg and 1 mm."""
TYPICAL = {"angle_error_deg": 10.0, "position_error_mm": 1.0}
"""Where the priors of mean errors centre: two angle classes, one position class."""
PPC_LEVEL = 0.99
"""A posterior predictive check passes when the observed statistic lies within this central
fraction of its replicates (two statistics for each strategy and threshold)."""
TAIL_QUANTILE = 0.9  # the tail statistic of the checks: this quantile of run means


class Candidate(NamedTuple):
    """A model of `error_model`'s family: with a run effect (``paired``) and a lost component."""

    paired: bool
    lost: bool


MODEL = Candidate(paired=True, lost=True)
CANDIDATES = {
    "paired, lost": MODEL,
    "paired, no lost component": Candidate(True, False),
    "unpaired, lost": Candidate(False, True),
}


def import_arviz():
    """ArviZ, imported without the FutureWarning with which 0.x announces its 1.0 refactor."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz

    return arviz


def highest_errors(classes: ClassSpace = ClassSpace()) -> dict:
    """The largest error each value can take: half the circle, the band less one class."""
    return {"angle_error_deg": 180.0,
            "position_error_mm": (classes.n_positions - 1) * classes.position_step_mm}  # fmt: skip


LOST_CONCENTRATION = 2.0  # a lost run's error / high ~ Beta(2 w, 2 (1 - w)): uniform at w = 1/2


class ErrorDistribution(dist.Distribution):
    """A run's mean error: lost with probability ``lost`` (then anywhere in ``[0, high]``, about
    ``where`` x ``high``: ``high`` Beta(2 ``where``, 2 (1 - ``where``)), as broad as a uniform),
    else 0 with probability ``zero`` or Gamma with shape ``concentration`` and mean
    ``exp(log_mean)``."""

    arg_constraints = {"zero": constraints.unit_interval, "lost": constraints.unit_interval,
                       "where": constraints.open_interval(0.0, 1.0),
                       "concentration": constraints.positive, "log_mean": constraints.real,
                       "high": constraints.positive}  # fmt: skip
    support = constraints.nonnegative

    def __init__(self, zero, lost, where, concentration, log_mean, high, *,
                 validate_args=None):  # fmt: skip
        # kept unbroadcast: the per-strategy terms are computed once, not once a run
        args = (zero, lost, where, concentration, log_mean, high)
        self.zero, self.lost, self.where, self.concentration, self.log_mean, self.high = (
            jnp.asarray(x, jnp.result_type(float)) for x in args
        )
        super().__init__(jnp.broadcast_shapes(*(jnp.shape(x) for x in args)),
                         validate_args=validate_args)  # fmt: skip

    def _lost(self) -> tuple:
        """A lost run's error / ``high``: its Beta's two concentrations."""
        return LOST_CONCENTRATION * self.where, LOST_CONCENTRATION * (1 - self.where)

    def sample(self, key, sample_shape=()):
        k_gamma, k_lost, k_which = jax.random.split(key, 3)
        shape = sample_shape + self.batch_shape
        gamma = jax.random.gamma(k_gamma, self.concentration, shape)
        gamma = gamma * jnp.exp(self.log_mean) / self.concentration
        lost = dist.Beta(*self._lost()).expand(shape).sample(k_lost) * self.high
        u = jax.random.uniform(k_which, shape)
        kept = jnp.where(u < self.zero * (1 - self.lost), 0.0, gamma)
        return jnp.where(u >= 1 - self.lost, lost, kept)

    def log_prob(self, value):
        # written out so that a run's terms are few and cheap, the normalisers a
        # strategy-threshold's (numpyro's Beta took log-gammas at every run: 60 % of a fit's
        # gradient went there)
        positive = value > 0
        y = jnp.where(positive, value, 1.0)
        k, log_rate = self.concentration, jnp.log(self.concentration) - self.log_mean
        gamma = (k * log_rate - jax.scipy.special.gammaln(k) + (k - 1) * jnp.log(y)
                 - jnp.exp(log_rate) * y)  # fmt: skip
        log_kept = jnp.log1p(-self.lost)
        found = log_kept + jnp.log1p(-self.zero) + gamma
        a, b = self._lost()
        x = jnp.clip(y / self.high, 1e-6, 1 - 1e-6)  # a Beta density may be infinite at the ends
        lost = (jnp.log(self.lost) - jnp.log(self.high) - jax.scipy.special.betaln(a, b)
                + (a - 1) * jnp.log(x) + (b - 1) * jnp.log1p(-x))  # fmt: skip
        lost = jnp.where(y <= self.high, lost, -jnp.inf)
        return jnp.where(positive, jnp.logaddexp(found, lost), log_kept + jnp.log(self.zero))

    @property
    def mean(self):
        return ((1 - self.lost) * (1 - self.zero) * jnp.exp(self.log_mean)
                + self.lost * self.where * self.high)  # fmt: skip


def _observation(params, high, u, candidate: Candidate) -> ErrorDistribution:
    """The distribution of ``y[s, t, r]`` given the parameters ``[s, t, 1]`` and run effects
    ``u[t, r]``."""
    lost = params["lost"] if candidate.lost else jnp.zeros_like(params["zero"])
    where = params["lost_where"] if candidate.lost else jnp.full_like(params["zero"], 0.5)
    return ErrorDistribution(params["zero"], lost, where, params["concentration"],
                             params["log_mean"] + u, high)  # fmt: skip


def error_model(y=None, *, shape, high: float, typical: float, candidate: Candidate = MODEL):
    """Run-mean errors ``y`` ``[strategy, threshold, run]`` (None: predict them at ``shape``),
    the largest possible error ``high`` and the priors' ``typical`` error, in the data's units."""
    n_strategies, n_thresholds, n_runs = shape
    strategies = numpyro.plate("strategy", n_strategies, dim=-3)
    thresholds = numpyro.plate("threshold", n_thresholds, dim=-2)
    runs = numpyro.plate("run", n_runs, dim=-1)
    with thresholds, strategies:
        params = {
            "log_mean": numpyro.sample("log_mean", dist.Normal(jnp.log(typical), 2.0)),
            "concentration": numpyro.sample("concentration", dist.Gamma(2.0, 0.5)),
            "zero": numpyro.sample("zero", dist.Beta(1.0, 1.0)),
        }
        if candidate.lost:
            params["lost"] = numpyro.sample("lost", dist.Beta(1.0, 4.0))
            params["lost_where"] = numpyro.sample("lost_where", dist.Beta(1.0, 1.0))
    tau, u = 0.0, 0.0
    if candidate.paired:
        with thresholds:
            tau = numpyro.sample("tau", dist.HalfNormal(1.0))
            with runs:
                u = tau * numpyro.sample("z", dist.Normal(0.0, 1.0))
    lost, where = params.get("lost", 0.0), params.get("lost_where", 0.0)
    found = (1 - lost) * (1 - params["zero"]) * jnp.exp(params["log_mean"] + tau**2 / 2)
    numpyro.deterministic("mean", jnp.swapaxes((found + lost * where * high)[..., 0], -1, -2))
    with thresholds, runs, strategies:
        numpyro.sample("y", _observation(params, high, u, candidate), obs=y)


def fit(y, high: float, typical: float, candidate: Candidate = MODEL, *, key=None,
        num_warmup: int = 500, num_samples: int = 500, num_chains: int = 2,
        progress: bool | str = False, coords=None):  # fmt: skip
    """NUTS on `error_model` for ``y`` ``[strategy, threshold, run]``: an ArviZ InferenceData
    with the posterior, the observed data, the divergences and, per run, the log-likelihood
    ``y_run`` ``[chain, draw, threshold, run]`` (`run_log_likelihood`) that LOO leaves out.

    The chains run in parallel where JAX has a device for each (on a CPU: the ``palpate``
    command makes one a core; in Python, ``jax.config.update("jax_num_cpu_devices", n)``
    before JAX's first operation), else one after another (`chain_method`). They start by the
    data's moments, with a first mass matrix from them (`starting_point`). ``progress``: a
    progress bar (a string: what its label says is fitted)."""
    y = np.asarray(y, np.float32)
    if y.ndim != 3 or np.isnan(y).any() or (y < 0).any() or (y > high).any():
        raise ValueError(f"y must be [strategy, threshold, run] within [0, {high}]")
    key = jax.random.PRNGKey(0) if key is None else key
    key_start, key_run = jax.random.split(key)
    start, inverse_mass = starting_point(y, high, typical, candidate, key_start, num_chains)
    method = chain_method(num_chains)
    data = (jnp.asarray(y), jnp.float32(high), jnp.float32(typical))
    state = _BEGIN[method](jax.random.split(key_run, num_chains), start, inverse_mass, *data,
                           candidate, num_warmup)  # fmt: skip
    total, kept = num_warmup + num_samples, []
    label = f"{num_chains} chains"
    label = f"{progress} ({label})" if isinstance(progress, str) else label
    with tqdm(total=total, desc=f"NUTS, {label}", unit="it", disable=not progress,
              leave=False) as bar:  # fmt: skip
        for done in range(0, total, PROGRESS_EVERY):
            length = min(PROGRESS_EVERY, total - done)
            state, drawn = _ITERATE[method](state, *data, candidate, num_warmup, length)
            first = max(num_warmup - done, 0)  # of this call's iterations, the first drawn
            kept.append(jax.tree.map(lambda x, first=first: np.asarray(x)[:, first:], drawn))
            bar.update(length)
    samples, diverging = jax.tree.map(lambda *x: np.concatenate(x, axis=1), *kept)
    flat = {k: v.reshape(-1, *v.shape[2:]) for k, v in samples.items()}
    loglik = run_log_likelihood(flat, y, high, candidate).reshape(num_chains, num_samples,
                                                                  *y.shape[1:])  # fmt: skip
    dims = {"tau": ["threshold"], "z": ["threshold", "run"], "mean": ["threshold", "strategy"],
            "y": ["strategy", "threshold", "run"], "y_run": ["threshold", "run"]}  # fmt: skip
    posterior = {k: v.reshape(num_chains, num_samples, *_site_shape(k, y.shape, squeeze=True))
                 for k, v in samples.items()}  # fmt: skip
    az = import_arviz()
    idata = az.from_dict(
        posterior=posterior,
        sample_stats={"diverging": diverging},
        log_likelihood={"y_run": loglik},  # a run's strategies together: LOO's unit
        observed_data={"y": y},
        coords=coords or {},
        dims=dims | {k: ["strategy", "threshold"] for k in posterior if k not in dims},
    )  # fmt: skip
    idata.attrs["candidate"] = repr(candidate)
    return idata


PROGRESS_EVERY = 50
"""Iterations in one call of a fit's program: its progress bar moves by these (a callback in
the program would report each iteration, but JAX's persistent cache keeps no program with one:
each run would compile its NUTS afresh: about 40 s a report, docs/performance.md)."""


def _bound(shape, high, typical, candidate: Candidate) -> tuple:
    """`error_model` for data of ``shape``, and its keyword arguments: the scales stay the
    programs' arguments, not their constants, so the programs compiled for one error serve the
    other (numpyro's ``MCMC`` traced, lowered and initialised afresh at each run)."""
    model = partial(error_model, shape=shape, candidate=candidate)
    return model, {"high": high, "typical": typical}


def _kernel(y, high, typical, candidate: Candidate, inverse_mass=None) -> tuple:
    """NUTS on `error_model` for ``y``, and the model's arguments (`_bound`; the data too are an
    argument)."""
    model, kwargs = _bound(y.shape, high, typical, candidate)
    kernel = NUTS(model, target_accept_prob=0.9, inverse_mass_matrix=inverse_mass)
    return kernel, ((y,), kwargs)


def _begin(key, start, inverse_mass, y, high, typical, candidate: Candidate, num_warmup: int):
    """A chain's first state (numpyro's ``HMCState``) at ``start``, warmup to come."""
    kernel, (args, kwargs) = _kernel(y, high, typical, candidate, inverse_mass)
    return kernel.init(key, num_warmup, start, args, kwargs)


def _iterate(state, y, high, typical, candidate: Candidate, num_warmup: int, length: int):
    """``length`` NUTS iterations of a chain from ``state``: the last state, and each
    iteration's draw (constrained, with ``mean``) ``{site: [iteration, *site shape]}`` and
    whether it diverged ``[iteration]``."""
    kernel, (args, kwargs) = _kernel(y, high, typical, candidate)
    # numpyro's kernel sets its sampler up in `init`: traced apart for that alone, it adds
    # nothing to this program; the adaptation goes on in `state`
    jax.eval_shape(lambda: kernel.init(state.rng_key, num_warmup, state.z, args, kwargs))

    def step(state, _):
        state = kernel.sample(state, args, kwargs)
        return state, (state.z, state.diverging)

    state, (z, diverging) = jax.lax.scan(step, state, length=length)
    return state, (jax.vmap(kernel.postprocess_fn(args, kwargs))(z), diverging)


def _by_chain(fn, mapped: int, shared: int, static: tuple) -> dict:
    """``fn`` for every chain, by `chain_method`: its first ``mapped`` arguments ``[chain,
    ...]``, the next ``shared`` the same for all, then its ``static`` ones."""
    in_axes = (0,) * mapped + (None,) * shared

    def one_after_another(*args):
        return jax.lax.map(lambda each: fn(*each, *args[mapped:]), args[:mapped])

    return {"parallel": jax.pmap(fn, in_axes=in_axes, static_broadcasted_argnums=static),
            "sequential": jax.jit(one_after_another, static_argnums=static)}  # fmt: skip


_BEGIN = _by_chain(_begin, 2, 4, (6, 7))
_ITERATE = _by_chain(_iterate, 1, 3, (4, 5, 6))


def starting_point(y, high: float, typical: float, candidate: Candidate, key,
                   num_chains: int):  # fmt: skip
    """Where `fit`'s chains start, ``{site: [chain, *site shape]}`` in the unconstrained space,
    and the sampler's first (diagonal) inverse mass matrix, a flat array in numpyro's order.

    Each strategy-threshold's positive run means give a Gamma by moments (mean ``m``, shape
    ``k``, ``n`` of them): ``log_mean`` starts at ``log m`` with variance ``1 / (k n + 1/4)``
    (the Gamma's information on its log mean, and the prior's), ``concentration`` at ``k`` with
    ``1 / (n (k^2 psi'(k) - k) + 1)`` (on its log); ``zero`` at the fraction of zeros, ``lost``
    at 2 %, ``lost_where`` at 1/2, ``tau`` at 0.3 and the run effects at 0, each with variance 1.
    A chain starts uniformly within two standard deviations of that point (numpyro's default
    start, uniform within 2 of 0, centred and scaled), so the chains still start apart.

    Why: with the identity as mass matrix, the step size fits the narrowest scale (a log mean's,
    a few hundredths) and warmup's first 100 iterations took two thirds of its steps; and a
    chain started at random could sit in a lost component that takes most runs (``lost`` near
    1, the Gamma on a few small errors) until the windows that set the mass matrix had begun.
    """
    y = np.asarray(y, np.float32)
    s, t, r = y.shape
    positive = y > 0
    n = positive.sum(-1, keepdims=True)
    m = np.where(n > 0, np.where(positive, y, 0).sum(-1, keepdims=True) / np.maximum(n, 1),
                 typical)  # fmt: skip
    var = np.where(positive, (y - m) ** 2, 0).sum(-1, keepdims=True) / np.maximum(n - 1, 1)
    k = np.where(n > 1, np.clip(m**2 / np.maximum(var, 1e-12), 0.5, 100.0), 1.0)
    cell = (s, t, 1)
    centre = {"log_mean": np.log(m), "concentration": k, "zero": (r - n + 0.5) / (r + 1)}
    shape_information = k**2 * scipy.special.polygamma(1, k) - k  # a run mean's, on log k
    variance = {"log_mean": 1 / (k * n + 0.25), "concentration": 1 / (n * shape_information + 1)}
    if candidate.lost:
        centre |= {"lost": np.full(cell, 0.02), "lost_where": np.full(cell, 0.5)}
    if candidate.paired:
        centre |= {"tau": np.full((t, 1), 0.3), "z": np.zeros((t, r))}
    scale = {name: np.sqrt(np.broadcast_to(variance.get(name, 1.0), value.shape), dtype=np.float32)
             for name, value in centre.items()}  # fmt: skip
    centre = {name: np.asarray(value, np.float32) for name, value in centre.items()}
    return _spread(centre, scale, key, jnp.asarray(y), jnp.float32(high), jnp.float32(typical),
                   candidate, num_chains)  # fmt: skip


@partial(jax.jit, static_argnums=(6, 7))
def _spread(centre, scale, key, y, high, typical, candidate: Candidate, num_chains: int):
    """`starting_point`'s ``centre`` unconstrained and its chains spread about it, in one
    program (unconstrain_fn's operations one by one: 0.6 s a process's first call, against
    0.14)."""
    model, kwargs = _bound(y.shape, high, typical, candidate)
    centre = unconstrain_fn(model, (y,), kwargs, centre)
    keys = dict(zip(sorted(centre), jax.random.split(key, len(centre)), strict=True))
    start = {name: value + scale[name] * jax.random.uniform(
                 keys[name], (num_chains, *value.shape), minval=-2.0, maxval=2.0)
             for name, value in centre.items()}  # fmt: skip
    return start, ravel_pytree(jax.tree.map(jnp.square, scale))[0]


def chain_method(num_chains: int) -> str:
    """How `fit` runs its chains: "parallel", a device a chain, where there are
    enough, else "sequential". Never "vectorized": the two chains' steps in one program took
    2.7 times as long on two cores as on two devices, and 1.3 times as long as one after the
    other on one (a tree waits for the deeper chain's, and XLA's loops run over
    both chains' arrays; docs/performance.md)."""
    return "parallel" if jax.local_device_count() >= num_chains else "sequential"


def _site_shape(name: str, shape, squeeze: bool = False) -> tuple:
    """A sample site's shape under `error_model`'s plates for data of ``shape`` (``squeeze``:
    without the plates' singleton dims)."""
    s, t, r = shape
    if name == "tau":
        return (t,) if squeeze else (t, 1)
    if name == "z":
        return (t, r)
    if name == "mean":
        return (t, s)
    return (s, t) if squeeze else (s, t, 1)


def _draws(idata, shape, draws: int | None = None) -> dict:
    """The posterior's sample sites as ``{name: [draw, *site shape]}`` (``draws`` of them,
    evenly spaced, or all)."""
    posterior = idata.posterior
    n = posterior.sizes["chain"] * posterior.sizes["draw"]
    pick = np.arange(n) if draws is None else np.linspace(0, n - 1, draws).astype(int)
    return {name: jnp.asarray(posterior[name].values.reshape(n, -1)[pick]
                              .reshape(len(pick), *_site_shape(name, shape)))
            for name in posterior.data_vars if name != "mean"}  # fmt: skip


def run_log_likelihood(samples: dict, y, high: float, candidate: Candidate,
                       n_nodes: int = 20) -> np.ndarray:  # fmt: skip
    """The log-likelihood of each run's strategies together, ``[draw, threshold, run]``, the
    run effect integrated out where there is one; ``samples`` ``{site: [draw, *site shape]}``,
    ``y`` ``[strategy, threshold, run]``.

    The integral over ``z[t, r]`` (the standardised run effect) is adaptive Gauss-Hermite: its
    ``n_nodes`` are centred and scaled at the mean and s.d. of ``z``'s posterior draws, where
    the integrand is, so few nodes are exact to many digits.
    """
    draws = {k: jnp.asarray(v) for k, v in samples.items() if k != "mean"}
    y = jnp.asarray(y, jnp.float32)
    return np.asarray(_run_log_likelihood(draws, y, jnp.float32(high), candidate, n_nodes))


@partial(jax.jit, static_argnums=(3, 4))
def _run_log_likelihood(draws, y, high, candidate: Candidate, n_nodes: int):
    if not candidate.paired:

        def unpaired(params):
            return _observation(params, high, 0.0, candidate).log_prob(y).sum(-3)

        return jax.lax.map(unpaired, draws, batch_size=16)
    x, w = np.polynomial.hermite_e.hermegauss(n_nodes)  # weight exp(-x^2 / 2)
    x = x[:, None, None, None]
    centre = jnp.mean(draws["z"], 0)  # [t, r]
    scale = jnp.maximum(jnp.std(draws["z"], 0), 1e-3)
    z = centre + scale * x  # [node, 1, t, r]: the strategies' axis to broadcast over
    # int f(z) N(z) dz ~ sum_k w_k / sqrt(2 pi) f(z_k) scale N(z_k) / N(x_k)
    log_w = np.log(w / np.sqrt(2 * np.pi))[:, None, None, None] + (x**2 - z**2) / 2 + jnp.log(scale)

    def paired(params):
        log_p = _observation(params, high, params["tau"] * z, candidate).log_prob(y).sum(-3)
        return jax.nn.logsumexp(log_w[:, 0] + log_p, axis=0)

    return jax.lax.map(paired, draws, batch_size=16)


def posterior_predictive_check(idata, candidate: Candidate, high: float, typical: float, *,
                               draws: int = 200, key=None) -> pd.DataFrame:  # fmt: skip
    """Replicate the runs from ``draws`` posterior draws and set the observed mean and tail
    (the `TAIL_QUANTILE` of run means) of each strategy and threshold among the replicates'.

    Returns:
        a row per threshold and strategy: the observed ``mean`` and ``tail``, the replicates'
        central `PPC_LEVEL` intervals of each, their posterior predictive p-values
        ``p_mean`` and ``p_tail`` (the fraction of replicates at least as large, ties halved)
        and ``passes``: both within the interval.
    """
    observed = idata.observed_data["y"]
    y = observed.values
    key = jax.random.PRNGKey(1) if key is None else key
    replicated = np.asarray(_replicate(key, _draws(idata, y.shape, draws), jnp.float32(high),
                                       jnp.float32(typical), candidate, y.shape))  # fmt: skip
    # over runs, then [..., threshold, strategy] as the table's rows run
    statistics = {
        "mean": lambda a: a.mean(-1).swapaxes(-1, -2),
        "tail": lambda a: np.quantile(a, TAIL_QUANTILE, axis=-1).swapaxes(-1, -2),
    }
    low, high_q = (1 - PPC_LEVEL) / 2, (1 + PPC_LEVEL) / 2
    columns = {}
    for name, statistic in statistics.items():
        seen, rep = statistic(y), statistic(replicated)  # [threshold, strategy], [draw, ...]
        columns[name] = seen
        columns[f"{name}_low"], columns[f"{name}_high"] = np.quantile(rep, [low, high_q], axis=0)
        columns[f"p_{name}"] = (rep > seen).mean(0) + 0.5 * (rep == seen).mean(0)
    index = pd.MultiIndex.from_product([observed.threshold.values, observed.strategy.values],
                                       names=["threshold", "strategy"])  # fmt: skip
    table = pd.DataFrame({k: v.ravel() for k, v in columns.items()}, index=index)
    table["passes"] = ((table.p_mean >= low) & (table.p_mean <= high_q)
                       & (table.p_tail >= low) & (table.p_tail <= high_q))  # fmt: skip
    return table


@partial(jax.jit, static_argnums=(4, 5))
def _replicate(key, draws, high, typical, candidate: Candidate, shape) -> jax.Array:
    """Run means ``[draw, *shape]`` replicated from posterior ``draws``, in one program (op by
    op, a process's first check took 6.5 s against 3.5; later ones alike, 2-3 s of draws)."""
    model, kwargs = _bound(shape, high, typical, candidate)
    return Predictive(model, draws)(key, **kwargs)["y"]


class Comparison(NamedTuple):
    """A Bayesian comparison of strategies, threshold by threshold.

    Attributes:
        chosen: the candidate LOO prefers, whose posterior the differences read.
        loo: ``az.compare`` of the candidates (leave one run out).
        pointwise: each candidate's ``az.loo``, its terms (``loo_i``) and Pareto k
            (``pareto_k``) ``[threshold, run]`` and the k above which ArviZ warns (``good_k``:
            0.67 at 1,000 draws).
        fits: each candidate's InferenceData (posterior ``mean`` ``[threshold, strategy]``).
        ppc: the chosen model's `posterior_predictive_check`.
        diagnostics: r_hat and bulk and tail ESS of the chosen model's means, and whether
            they pass (``converged``: r_hat < 1.01, bulk and tail ESS >= 400).
        differences: a row per pair and threshold: the posterior mean of ``difference`` (``a``
            minus ``b``), its HDI, the ROPE half-width, ``p_rope`` (the mass inside it),
            ``p_lower`` (that ``a``'s mean error is the smaller), ``ppc_passes`` and
            ``converged`` (both strategies' checks there) and ``verdict``: "a lower" /
            "b lower" (the HDI outside the ROPE), "equivalent" (inside it), "undecided", or
            "no verdict: ..." where a check fails.
    """

    chosen: str
    loo: pd.DataFrame
    pointwise: dict
    fits: dict
    ppc: pd.DataFrame
    diagnostics: pd.DataFrame
    differences: pd.DataFrame


def compare_strategies(results: xr.Dataset, value: str, *, strategies=None, key=None, rope=None,
                       candidates=CANDIDATES, hdi_prob: float = 0.94, classes=ClassSpace(),
                       progress: bool = False, **mcmc) -> Comparison:  # fmt: skip
    """Fit every candidate to the run means of ``value`` (paired by run), choose by LOO, check
    the choice against the data, and compare every pair of strategies at every threshold.

    Args:
        key: PRNG key (default ``PRNGKey(0)``); every candidate's fit uses it.
        rope: the ROPE half-width (default `ROPES`).
        mcmc: `fit`'s sampler settings (``num_warmup``, ``num_samples``, ``num_chains``).
    """
    rope = ROPES.get(value) if rope is None else rope
    if rope is None or value not in TYPICAL:
        raise ValueError(f"no prior scale or ROPE for {value!r}; known: {sorted(TYPICAL)}")
    means = run_means(results, value, strategies).transpose("strategy", "threshold", "run")
    names = [str(s) for s in means.strategy.values]
    if len(names) < 2:
        raise ValueError("a comparison needs at least two strategies")
    coords = {"threshold": means.threshold.values, "strategy": names,
              "run": np.arange(means.sizes["run"])}  # fmt: skip
    high, typical = highest_errors(classes)[value], TYPICAL[value]
    key = jax.random.PRNGKey(0) if key is None else key
    fits = {name: fit(means.values, high, typical, c, key=key,
                      progress=progress and f"{value}: {name}",
                      coords=coords, **mcmc) for name, c in candidates.items()}  # fmt: skip
    az = import_arviz()
    with warnings.catch_warnings():  # ArviZ warns of Pareto k (`pointwise` has them), and
        warnings.simplefilter("ignore", UserWarning)  # az.compare of its own scale choice
        # and ArviZ 0.23's az.compare sorts in place, which pandas 3.1 deprecates
        warnings.filterwarnings("ignore", "The inplace keyword", DeprecationWarning)
        pointwise = {name: az.loo(f, pointwise=True) for name, f in fits.items()}
        loo = az.compare(pointwise, ic="loo")
    chosen = str(loo.index[0])
    posterior = fits[chosen].posterior
    ppc = posterior_predictive_check(fits[chosen], candidates[chosen], high, typical,
                                     key=jax.random.fold_in(key, 1))  # fmt: skip
    summary = az.summary(fits[chosen], var_names=["mean"], kind="diagnostics", round_to="none")
    diagnostics = pd.DataFrame(
        summary[["r_hat", "ess_bulk", "ess_tail"]].to_numpy(),
        index=pd.MultiIndex.from_product([coords["threshold"], names],
                                         names=["threshold", "strategy"]),
        columns=["r_hat", "ess_bulk", "ess_tail"],
    )  # fmt: skip
    diagnostics["converged"] = ((diagnostics.r_hat < 1.01) & (diagnostics.ess_bulk >= 400)
                                & (diagnostics.ess_tail >= 400))  # fmt: skip
    converged = diagnostics.converged
    rows = []
    for a, b in itertools.combinations(names, 2):
        difference = posterior["mean"].sel(strategy=a) - posterior["mean"].sel(strategy=b)
        for threshold in coords["threshold"]:
            draws = difference.sel(threshold=threshold).values.ravel()
            low, high_hdi = az.hdi(draws, hdi_prob=hdi_prob)
            fits_here = bool(ppc.passes.loc[(threshold, a)] and ppc.passes.loc[(threshold, b)])
            mixed = bool(converged.loc[(threshold, a)] and converged.loc[(threshold, b)])
            rows.append({"a": a, "b": b, "threshold": float(threshold),
                         "difference": float(draws.mean()), "hdi_low": float(low),
                         "hdi_high": float(high_hdi), "rope": rope,
                         "p_rope": float(np.mean(np.abs(draws) < rope)),
                         "p_lower": float(np.mean(draws < 0)), "ppc_passes": fits_here,
                         "converged": mixed,
                         "verdict": _verdict(low, high_hdi, rope, fits_here, mixed)})  # fmt: skip
    return Comparison(chosen, loo, pointwise, fits, ppc, diagnostics, pd.DataFrame(rows))


def _verdict(low: float, high: float, rope: float, fits: bool, converged: bool) -> str:
    """Kruschke's HDI + ROPE decision, given only where the model fits and has converged."""
    if not fits:
        return "no verdict: the model does not fit"
    if not converged:
        return "no verdict: not converged"
    if high < -rope:
        return "a lower"
    if low > rope:
        return "b lower"
    if -rope <= low and high <= rope:
        return "equivalent"
    return "undecided"
