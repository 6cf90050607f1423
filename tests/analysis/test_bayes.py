import jax
import numpy as np
import pandas as pd
import pytest

from palpate.analysis.bayes import compare_groups


def hurdle(rng, n, pi, mu, sigma):
    return np.where(rng.uniform(size=n) < pi, rng.lognormal(mu, sigma, n), 0.0)


@pytest.fixture(scope="module")
def synthetic():
    """Three groups of known hurdle log-normal errors; b and c have the same mean."""
    rng = np.random.default_rng(0)
    # c's mean equals b's: pi_c exp(0.6 + 0.32) = 0.5 exp(1.0 + 0.32)
    truth = {"a": (0.9, 0.0, 0.5), "b": (0.5, 1.0, 0.8), "c": (0.5 * np.exp(0.4), 0.6, 0.8)}
    frame = pd.DataFrame([{"g": g, "y": y} for g, p in truth.items()
                          for y in hurdle(rng, 500, *p)])  # fmt: skip
    means = {g: pi * np.exp(mu + sigma**2 / 2) for g, (pi, mu, sigma) in truth.items()}
    return frame, truth, means


def test_the_model_recovers_known_parameters_and_differences(synthetic):
    frame, truth, means = synthetic
    fit = compare_groups(frame, "y", "g", rope=0.1, key=jax.random.PRNGKey(1))
    assert fit.converged, fit.diagnostics
    posterior = fit.idata.posterior
    for g, (pi, mu, sigma) in truth.items():
        assert float(posterior.pi.sel(group=g).mean()) == pytest.approx(pi, abs=0.06)
        assert float(posterior.mu.sel(group=g).mean()) == pytest.approx(mu, abs=0.15)
        assert float(posterior.sigma.sel(group=g).mean()) == pytest.approx(sigma, abs=0.1)
    rows = fit.differences.set_index(["a", "b"])
    for (a, b), row in rows.iterrows():
        true = means[b] - means[a]
        assert row.hdi_low < true < row.hdi_high, (a, b, true, row)
    assert rows.loc[("a", "b"), "p_better"] > 0.99 and rows.loc[("a", "b"), "p_rope"] < 0.01
    equal = rows.loc[("b", "c")]  # equal means: no side is favoured
    assert equal.hdi_low < 0 < equal.hdi_high and 0.05 < equal.p_better < 0.95


def test_a_failed_convergence_check_is_reported(synthetic):
    frame, _, _ = synthetic
    fit = compare_groups(frame, "y", "g", rope=0.1, num_warmup=5, num_samples=20, num_chains=2)
    assert not fit.converged
    assert (fit.diagnostics.ess_bulk < 400).any()


def test_bad_input_is_refused():
    frame = pd.DataFrame({"g": ["a", "a", "b", "b"], "y": [1.0, -1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="non-negative"):
        compare_groups(frame, "y", "g", rope=0.1)
    with pytest.raises(ValueError, match="no default ROPE"):
        compare_groups(frame.assign(y=1.0), "y", "g")
