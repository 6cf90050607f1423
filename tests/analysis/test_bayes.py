import subprocess
import sys
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree
from numpyro.infer.util import initialize_model
from scipy import integrate, special, stats

from palpate.analysis import bayes
from palpate.analysis.bayes import (
    CANDIDATES,
    Candidate,
    ErrorDistribution,
    compare_strategies,
    error_model,
    fit,
    highest_errors,
    posterior_predictive_check,
    run_log_likelihood,
    starting_point,
)
from tests.analysis.synthetic import FACTORS, LOST_FAR, true_difference

HIGH = highest_errors()["angle_error_deg"]


def test_the_error_distribution_is_normalised_and_has_its_mean():
    for where in (0.5, 0.7):  # lost runs uniform, and lost mostly far out
        d = ErrorDistribution(zero=0.2, lost=0.1, where=where, concentration=3.0,
                              log_mean=np.log(6.0), high=HIGH)  # fmt: skip
        log_prob = jax.jit(d.log_prob)  # quad calls it thousands of times
        density = lambda y, f=log_prob: float(jnp.exp(f(jnp.float32(y))))  # noqa: E731
        # float32's roundoff bounds what quad can reach: ask 1e-6, not its default 1.5e-8
        mass = integrate.quad(density, 0, HIGH, points=[6.0, 30.0, 170.0], limit=400,
                              epsabs=1e-6, epsrel=1e-6)[0]  # fmt: skip
        assert mass + float(jnp.exp(d.log_prob(0.0))) == pytest.approx(1.0, abs=1e-3)
        draws = jax.jit(d.sample, static_argnums=1)(jax.random.PRNGKey(0), (1_000_000,))
        assert float(draws.mean()) == pytest.approx(float(d.mean), rel=0.01)
        assert float((draws == 0).mean()) == pytest.approx(0.9 * 0.2, abs=0.005)
        far = stats.beta(2 * where, 2 * (1 - where)).sf(40 / HIGH)  # the gamma stays below 40
        assert float((draws > 40).mean()) == pytest.approx(0.1 * far, abs=0.005)


def test_the_error_density_is_its_mixture_of_scipys_gamma_and_beta():
    zero, lost, where, k, mean = 0.2, 0.1, 0.7, 3.0, 6.0
    d = ErrorDistribution(zero, lost, where, k, np.log(mean), HIGH)
    y = np.array([0.5, 6.0, 30.0, 100.0, 179.0, 181.0])  # the last beyond a lost run's reach
    density = ((1 - lost) * (1 - zero) * stats.gamma(k, scale=mean / k).pdf(y)
               + lost * stats.beta(2 * where, 2 * (1 - where)).pdf(y / HIGH) / HIGH)  # fmt: skip
    np.testing.assert_allclose(d.log_prob(jnp.asarray(y, jnp.float32)), np.log(density),
                               rtol=1e-5)  # fmt: skip
    assert float(d.log_prob(0.0)) == pytest.approx(np.log((1 - lost) * zero), rel=1e-6)


@pytest.mark.parametrize("candidate", list(CANDIDATES.values()))
def test_the_chains_start_by_the_data_apart_in_numpyros_layout(candidate):
    rng = np.random.default_rng(1)
    y = rng.gamma(4.0, 2.5, (2, 3, 50)).astype(np.float32)  # [strategy, threshold, run]
    y[0, 1, :10] = 0.0  # ten runs without an error
    start, inverse_mass = starting_point(y, HIGH, 10.0, candidate, jax.random.PRNGKey(0), 2)
    model = partial(error_model, shape=y.shape, high=HIGH, typical=10.0, candidate=candidate)
    sites = initialize_model(jax.random.PRNGKey(0), model, model_args=(jnp.asarray(y),))
    flat, unravel = ravel_pytree(sites.param_info.z)
    assert {k: v.shape for k, v in start.items()} == {
        k: (2, *v.shape) for k, v in sites.param_info.z.items()
    }
    assert inverse_mass.shape == flat.shape
    variance = unravel(inverse_mass)
    kept = y[0, 1, 10:]  # the cell with zeros: 40 positive run means
    k = kept.mean() ** 2 / kept.var(ddof=1)
    expected = {"log_mean": (np.log(kept.mean()), 1 / (40 * k + 0.25)),
                "concentration": (np.log(k), 1 / (40 * (k**2 * special.polygamma(1, k) - k) + 1)),
                "zero": (special.logit(10.5 / 51), 1.0)}  # fmt: skip
    for name, (centre, var) in expected.items():
        assert float(variance[name][0, 1, 0]) == pytest.approx(var, rel=1e-4)
        offset = np.abs(np.asarray(start[name][:, 0, 1, 0]) - centre)
        assert (offset <= 2 * np.sqrt(var) + 1e-5).all() and offset[0] != offset[1]
    if candidate.paired:  # run effects start apart, within numpyro's default radius of 0
        z = np.asarray(start["z"])
        assert (np.abs(z) <= 2).all() and not np.allclose(z[0], z[1])
    assert np.isfinite(sites.potential_fn(jax.tree.map(lambda v: v[0], start)))


def test_a_fit_is_the_same_however_its_iterations_are_called(monkeypatch, capsys):
    """`fit` runs its iterations PROGRESS_EVERY at a time, the chains' state carried from one
    call to the next: other calls give the same draws, and warmup's are left out."""
    y = np.random.default_rng(2).gamma(4.0, 2.5, (2, 2, 20)).astype(np.float32)
    unpaired = CANDIDATES["unpaired, lost"]
    settings = {"key": jax.random.PRNGKey(3), "num_warmup": 30, "num_samples": 20}
    whole = fit(y, HIGH, 10.0, unpaired, **settings)  # one call of all 50
    monkeypatch.setattr(bayes, "PROGRESS_EVERY", 25)  # warmup's end falls inside the second
    split = fit(y, HIGH, 10.0, unpaired, progress="the split fit", **settings)
    assert "NUTS, the split fit (2 chains)" in capsys.readouterr().err  # its bar says which
    assert whole.posterior.sizes == {"chain": 2, "draw": 20, "strategy": 2, "threshold": 2}
    for name, draws in whole.posterior.items():
        np.testing.assert_allclose(split.posterior[name], draws, rtol=1e-5, err_msg=name)
    assert not np.allclose(whole.posterior["log_mean"][0], whole.posterior["log_mean"][1])


PARALLEL_AND_SEQUENTIAL = """
import sys
import jax
jax.config.update("jax_num_cpu_devices", 2)
import numpy as np
from palpate.analysis import bayes
y = np.random.default_rng(2).gamma(4.0, 2.5, (2, 2, 20)).astype(np.float32)
draws = []
for method in ("parallel", "sequential"):
    bayes.chain_method = lambda num_chains, method=method: method
    idata = bayes.fit(y, 180.0, 10.0, bayes.CANDIDATES["unpaired, lost"],
                      key=jax.random.PRNGKey(3), num_warmup=30, num_samples=20)
    draws.append(idata.posterior["log_mean"].values)
np.save(sys.argv[1], np.stack(draws))
"""


def test_the_chains_draw_the_same_on_a_device_each_as_in_turn_on_one(tmp_path):
    """Where JAX has a device a chain, `fit` maps the chains over them (`jax.pmap`), else it
    runs them in turn in one program (`jax.lax.map`): the same draws either way, but for the
    programs' rounding, which the chains' dynamics grow (0.25 % after 50 iterations). In a
    child, as this process has one device."""
    out = tmp_path / "draws.npy"
    subprocess.run([sys.executable, "-c", PARALLEL_AND_SEQUENTIAL, str(out)], check=True)
    parallel, sequential = np.load(out)
    assert parallel.shape == (2, 20, 2, 2)  # [chain, draw, strategy, threshold]
    np.testing.assert_allclose(parallel, sequential, rtol=0.01)
    assert not np.allclose(parallel[0], parallel[1], rtol=0.01)  # the chains apart


def test_the_run_likelihood_integrates_the_run_effect_out():
    """Adaptive Gauss-Hermite against a brute-force grid over the run effect."""
    rng = np.random.default_rng(0)
    y = rng.gamma(3.0, 3.0, (3, 2, 4)).astype(np.float32)  # [strategy, threshold, run]
    n = 5
    samples = {"log_mean": jnp.asarray(rng.normal(2.0, 0.2, (n, 3, 2, 1))),
               "concentration": jnp.asarray(rng.uniform(2, 5, (n, 3, 2, 1))),
               "zero": jnp.full((n, 3, 2, 1), 0.05), "lost": jnp.full((n, 3, 2, 1), 0.05),
               "lost_where": jnp.full((n, 3, 2, 1), 0.7),
               "tau": jnp.asarray(rng.uniform(0.2, 0.6, (n, 2, 1))),
               "z": jnp.asarray(rng.normal(0, 1, (n, 2, 4)))}  # fmt: skip
    candidate = Candidate(paired=True, lost=True)
    got = run_log_likelihood(samples, y, HIGH, candidate)
    from palpate.analysis.bayes import _observation

    z = np.linspace(-8, 8, 4001)
    grid_log_p = jax.jit(lambda params, u: _observation(params, HIGH, u, candidate)
                         .log_prob(y).sum(-3))  # fmt: skip
    for i in range(n):
        params = {k: v[i] for k, v in samples.items()}
        u = params["tau"] * jnp.asarray(z)[:, None, None, None]  # [grid, 1, t, 1]
        log_p = grid_log_p(params, u)  # [grid, t, r]
        integrand = np.exp(np.asarray(log_p, float)) * np.exp(-(z**2) / 2)[:, None, None]
        expected = np.log(np.trapezoid(integrand, z, axis=0) / np.sqrt(2 * np.pi))
        np.testing.assert_allclose(got[i], expected, rtol=1e-4)


def test_the_bayesian_interval_covers_the_known_difference(comparison):
    results, fit = comparison
    assert fit.chosen == "paired, lost"  # LOO prefers the run effect and the lost component
    run_log_lik = fit.fits[fit.chosen].log_likelihood["y_run"]  # what LOO left out: one run
    assert run_log_lik.dims == ("chain", "draw", "threshold", "run")
    assert run_log_lik.sizes["run"] == results.sizes["run"]
    d = fit.differences.set_index("threshold")
    truth = true_difference(FACTORS, LOST_FAR)
    assert ((d.hdi_low <= truth) & (truth <= d.hdi_high)).all(), (d, truth)
    assert d.ppc_passes.all() and d.converged.all()
    # convergence is judged on unrounded diagnostics (az.summary rounds r_hat to 0.01)
    assert (fit.diagnostics.r_hat * 100 % 1 != 0).any() and (fit.diagnostics.r_hat < 1.01).all()
    assert fit.diagnostics.converged.all()
    assert d.verdict.iloc[1] == "a lower"  # the HDI is below the ROPE
    assert d.verdict.iloc[0] in ("undecided", "equivalent")


def test_the_checks_flag_a_model_without_the_tail(comparison):
    results, fit = comparison
    name = "paired, no lost component"
    ppc = posterior_predictive_check(fit.fits[name], CANDIDATES[name], HIGH, 10.0)
    assert not ppc.passes.all()
    assert fit.loo.loc[name, "elpd_diff"] > 4 * fit.loo.loc[name, "dse"]  # LOO agrees


def test_compare_strategies_refuses_what_it_cannot_model(comparison):
    results, _ = comparison
    with pytest.raises(ValueError, match="no prior scale"):
        compare_strategies(results, "taps")
    with pytest.raises(ValueError, match="two strategies"):
        compare_strategies(results, "angle_error_deg", strategies=["a"])
