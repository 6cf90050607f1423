"""Where the time of the report's Bayesian comparison goes: one NUTS fit of
`palpate.analysis.bayes.error_model` at the default report's shape, beside its own gradient.

- the potential's value and gradient in one loop of steps (velocity Verlet), the bound a
  sampler's step could reach, and the same steps in a loop nested in a loop, as numpyro's
  samplers run them (a step inside the sampling loop and the tree's loop);
- `palpate.analysis.bayes.fit` itself (2 chains, 500 warmup and 500 draws), twice: its first
  call compiles its programs, its second finds them compiled (as the report's second error
  does: the data and scales are the programs' arguments);
- the same fit by numpyro's ``MCMC`` (as `fit` ran it until its own programs), its chains
  vectorised in one program and as `palpate.analysis.bayes.chain_method` runs them (in
  parallel, a CPU device a core, as the ``palpate`` command sets JAX up), and the latter from
  numpyro's default start (uniform within 2 of 0, the identity as first mass matrix) in place
  of `palpate.analysis.bayes.starting_point`: its time, the leapfrog steps of warmup by window
  of 50 iterations and of sampling, and the time a step takes.

The data are run means drawn from the model itself, at the report's shape (3 strategies x 21
thresholds x 100 runs) and at parameters like the default report's angle errors (a Gamma mean of
6 deg, a concentration of 3, a twentieth of runs lost; ``--results FILE`` reads a results.nc
instead).

    python benchmarks/bayes_comparison.py [--results FILE] [--value angle_error_deg]
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from numpyro import handlers
from numpyro.infer import MCMC, NUTS
from numpyro.infer.hmc_util import euclidean_kinetic_energy, velocity_verlet
from numpyro.infer.util import initialize_model

from palpate.analysis import bayes
from palpate.analysis.statistics import run_means
from palpate.cores import a_cpu_device_a_core
from palpate.io.results import load_results

SHAPE = (3, 21, 100)
TRUTH = {"log_mean": np.log(6.0), "concentration": 3.0, "zero": 0.01, "lost": 0.05,
         "lost_where": 0.5, "tau": 0.3}  # fmt: skip
STEPS = 200  # Verlet steps a timing averages over


def run_means_of(args) -> np.ndarray:
    """``y [strategy, threshold, run]``: from ``args.results``, or drawn from the model."""
    if args.results:
        means = run_means(load_results(args.results), args.value, None)
        return np.asarray(means.transpose("strategy", "threshold", "run").values, np.float32)
    high, typical = bayes.highest_errors()[args.value], bayes.TYPICAL[args.value]
    model = partial(bayes.error_model, shape=SHAPE, high=high, typical=typical)
    s, t, _ = SHAPE
    truth = {k: jnp.full((t, 1) if k == "tau" else (s, t, 1), v) for k, v in TRUTH.items()}
    trace = handlers.trace(handlers.seed(handlers.condition(model, truth), 0)).get_trace()
    return np.clip(np.asarray(trace["y"]["value"], np.float32), 0.0, high)


def time_steps(potential, x, nested: bool) -> float:
    """Seconds a Verlet step takes in one loop of `STEPS` (``nested``: 10 loops of 20)."""
    init, update = velocity_verlet(potential, euclidean_kinetic_energy)
    state, inverse_mass = init(x, jnp.zeros_like(x)), jnp.ones_like(x)

    def steps(n, s):
        return jax.lax.fori_loop(0, n, lambda _, s: update(1e-4, inverse_mass, s), s)

    run = jax.jit(lambda s: jax.lax.fori_loop(0, 10, lambda _, s: steps(20, s), s)
                  if nested else steps(STEPS, s))  # fmt: skip
    jax.block_until_ready(run(state))
    start = time.perf_counter()
    jax.block_until_ready(run(state))
    return (time.perf_counter() - start) / STEPS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", help="a results.nc (default: run means drawn from the model)")
    parser.add_argument("--value", default="angle_error_deg", choices=sorted(bayes.TYPICAL))
    args = parser.parse_args()
    a_cpu_device_a_core()  # as the palpate command does
    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), "
          f"{jax.local_device_count()} of them")  # fmt: skip
    y = jnp.asarray(run_means_of(args))
    high, typical = bayes.highest_errors()[args.value], bayes.TYPICAL[args.value]
    model = partial(bayes.error_model, shape=y.shape, high=high, typical=typical)
    info = initialize_model(jax.random.PRNGKey(0), model, model_args=(y,))
    x, unravel = ravel_pytree(info.param_info.z)
    potential = lambda x: info.potential_fn(unravel(x))  # noqa: E731
    one, nested = time_steps(potential, x, False), time_steps(potential, x, True)
    print(f"y {tuple(y.shape)}, {x.size} unconstrained parameters")
    print(f"a Verlet step: {one * 1e3:.2f} ms in one loop, {nested * 1e3:.2f} ms in a loop in "
          f"a loop ({nested / one:.1f}x)")  # fmt: skip

    for call in ("first", "second"):
        begun = time.perf_counter()
        bayes.fit(y, high, typical, key=jax.random.PRNGKey(2))
        print(f"bayes.fit, its {call} call: {time.perf_counter() - begun:.0f} s"
              + (" (compilation included)" if call == "first" else ""))  # fmt: skip

    ours = bayes.starting_point(y, high, typical, bayes.MODEL, jax.random.PRNGKey(2), 2)
    for method, start in (("vectorized", ours), (bayes.chain_method(2), None),
                          (bayes.chain_method(2), ours)):  # fmt: skip
        time_nuts(model, y, method, start)


def time_nuts(model, y, method: str, start) -> None:
    """One fit by numpyro's ``MCMC``, as `palpate.analysis.bayes.fit` ran it, its chains run
    by ``method`` from ``start`` (`palpate.analysis.bayes.starting_point`'s, or None:
    numpyro's default); the steps the wall waits for: each iteration's longer tree where the
    chains run in one program ("vectorized"), the chain with more steps where they run
    apart."""
    jax.clear_caches()  # each compiles its programs afresh: the times compare
    label = "numpyro's default start" if start is None else "palpate's start"
    init_params, inverse_mass = (None, None) if start is None else start
    mcmc = MCMC(NUTS(model, target_accept_prob=0.9, inverse_mass_matrix=inverse_mass),
                num_warmup=500, num_samples=500, num_chains=2, chain_method=method,
                progress_bar=False)  # fmt: skip

    def waited(steps):
        return steps.max(0) if method == "vectorized" else steps[steps.sum(1).argmax()]

    begun = time.perf_counter()
    mcmc.warmup(jax.random.PRNGKey(0), y, init_params=init_params, extra_fields=("num_steps",),
                collect_warmup=True)  # fmt: skip
    warmup_steps = waited(np.asarray(mcmc.get_extra_fields(group_by_chain=True)["num_steps"]))
    warmup = time.perf_counter() - begun
    begun = time.perf_counter()
    mcmc.run(jax.random.PRNGKey(1), y, extra_fields=("num_steps",))
    sample_steps = waited(np.asarray(mcmc.get_extra_fields(group_by_chain=True)["num_steps"]))
    sampling = time.perf_counter() - begun
    windows = warmup_steps.reshape(-1, 50).sum(1)
    print(f"numpyro's MCMC, 2 chains {method}, {label}, {warmup + sampling:.0f} s:")
    print(f"  warmup {warmup:.0f} s (compilation included), {warmup_steps.sum()} steps; by 50 "
          f"iterations: {' '.join(str(int(w)) for w in windows)}")  # fmt: skip
    print(f"  sampling {sampling:.0f} s (compilation included), {sample_steps.sum()} steps, "
          f"{sampling / sample_steps.sum() * 1e3:.2f} ms a step, {sample_steps.mean():.0f} steps "
          "an iteration")  # fmt: skip


if __name__ == "__main__":
    main()
