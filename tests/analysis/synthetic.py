"""Synthetic results with known differences, drawn from none of palpate's models: paired run
effects, skewed noise and a tail of lost runs."""

import jax
import numpy as np
import xarray as xr

LOST, LOST_RANGE, RUN_MEAN = 0.1, (40.0, 100.0), 10.0
# the Bayesian comparison's case: 5 % of runs lost far out, as the weighted prior's are
FACTORS, LOST_FAR, LOST_FAR_RANGE = [1.0, 2.0], 0.05, (100.0, 170.0)


def paired_results(rng, factors, n_runs: int, lost: float = LOST, lost_range=LOST_RANGE,
                   cv: float = 0.25) -> xr.Dataset:  # fmt: skip
    """Errors of strategies "a" and "b" at one threshold per entry of ``factors``: on run ``r``
    ``y = b_r m_s e_rs`` (``b_r`` ~ Gamma, mean `RUN_MEAN`, shared by the strategies; ``e`` ~
    Gamma, mean 1; both of coefficient of variation ``cv``; ``m_a = 1``, ``m_b`` the factor),
    replaced with probability ``lost`` by a lost run's, uniform over ``lost_range``. One
    decision a run, so run means are these values."""
    n = len(factors)
    shape = cv**-2
    run = rng.gamma(shape, RUN_MEAN / shape, (n, n_runs, 1))
    m = np.stack([np.ones(n), np.asarray(factors, float)], -1)[:, None, :]
    y = run * m * rng.gamma(shape, 1 / shape, (n, n_runs, 2))
    y = np.where(rng.uniform(size=y.shape) < lost, rng.uniform(*lost_range, y.shape), y)
    values = y.transpose(2, 0, 1)[..., None]  # [strategy, threshold, run, decision]
    dims = ("strategy", "threshold", "run", "decision")
    return xr.Dataset(
        {"angle_error_deg": (dims, values), "position_error_mm": (dims, values / 10.0),
         "run_key": (("run", "key_word"), np.stack([np.arange(n_runs), np.zeros(n_runs)], 1)
                     .astype(np.uint32))},
        coords={"strategy": ["a", "b"], "threshold": np.arange(n) / max(n, 1),
                "run": np.arange(n_runs), "decision": [0]},
    )  # fmt: skip


def true_difference(factors, lost: float = LOST) -> np.ndarray:
    """The mean error of "a" minus that of "b" in `paired_results`: the lost runs' cancel."""
    return (1 - lost) * RUN_MEAN * (1.0 - np.asarray(factors, float))


def bayesian_case():
    """Run means not drawn from the Bayesian model, and their comparison of the angle errors
    (`palpate.analysis.bayes.compare_strategies`): `paired_results` of 100 runs, Gamma run
    effects and noise about 10 deg, 5 % of runs lost between 100 and 170 deg; "b" errs twice as
    much at the second threshold."""
    from palpate.analysis.bayes import compare_strategies

    results = paired_results(np.random.default_rng(5), FACTORS, 100, LOST_FAR, LOST_FAR_RANGE)
    return results, compare_strategies(results, "angle_error_deg", key=jax.random.PRNGKey(2))


def calibration_curves(angle, position, taps, capped=None, se=0.1, capped_se=0.0,
                       thresholds=(0.0, 0.5, 0.9, 0.99)) -> xr.Dataset:  # fmt: skip
    """`palpate.analysis.calibration.measure`-shaped curves with the given means over
    ``thresholds``, none lost, none ``capped`` unless given, one standard error ``se`` for the
    errors and taps and ``capped_se`` for the fraction capped."""
    n = len(thresholds)
    capped = np.zeros(n) if capped is None else capped
    mean = {"angle_error_deg": angle, "position_error_mm": position, "taps": taps,
            "capped": capped, "lost": np.zeros(n)}  # fmt: skip
    ses = dict.fromkeys(mean, se) | {"capped": capped_se}
    data = {name: (("stat", "threshold"), np.stack([np.asarray(v, float), np.full(n, ses[name])]))
            for name, v in mean.items()}  # fmt: skip
    return xr.Dataset(data, coords={"stat": ["mean", "se"], "threshold": list(thresholds)})
