"""The paper's statistics (Table 1, one-way ANOVA in Tables 2-4), and comparisons that hold.

The unit of observation matters. The decisions of a run are not independent (a run that loses
the contour errs for many decisions), so the unit is the run: its mean error at one threshold.
Runs are paired: run ``i`` uses the same PRNG key (``run_key``) for every strategy and
threshold, so it starts at the same place and draws the same noise, and the difference between
two strategies is best measured within runs (`paired_comparison`, per threshold, Holm-adjusted;
`blocked_anova`, the omnibus with run as a block). Pooling thresholds lets the spread between
them dominate the error term.

The paper's Tables 1-4 pool about 150 run means per strategy over thresholds, angles in
classes (`paper_observations`; the inference is in docs/method.md). For independent groups:
Welch's ANOVA, Kruskal-Wallis, Tukey HSD, Games-Howell and effect sizes with intervals.
Functions take a tidy DataFrame (a row per observation, a group column and value columns) or
an experiment's results Dataset, which `tidy_errors` turns into one.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
import pandas as pd
import xarray as xr
from scipy import stats

from palpate.models.classes import ClassSpace

__all__ = [
    "ERRORS",
    "PAPER_ALPHA",
    "PAPER_VALUES",
    "AnovaResult",
    "anova_oneway",
    "blocked_anova",
    "cohens_d",
    "describe",
    "eta_squared",
    "games_howell",
    "group_values",
    "kruskal",
    "observations",
    "paired_comparison",
    "pairwise_anova",
    "paper_observations",
    "rm_anova",
    "run_means",
    "tidy_errors",
    "tukey_hsd",
    "welch_anova",
]

ERRORS = ("angle_error_deg", "position_error_mm")
PAPER_ALPHA = 0.001  # the paper's significance level
PAPER_VALUES = ("angle_error_classes", "position_error_classes")  # `paper_observations`
PAPER_RUNS_PER_THRESHOLD = 7  # 7 x 21 thresholds = 147 observations: docs/method.md
NORMALITY_ALPHA = 0.05  # Shapiro-Wilk level below which paired differences are not normal
BOOTSTRAP_BATCH_VALUES = 10**7  # resampled values held at once (80 MB): `paired_comparison`


def tidy_errors(results: xr.Dataset, unit: str = "run", thresholds=None) -> pd.DataFrame:
    """Per-observation errors of an experiment: one row per strategy, threshold, run (and
    decision, if ``unit`` is ``"decision"``), with columns `ERRORS`. ``unit="run"`` averages a
    run's decisions. ``thresholds`` selects thresholds (all by default, as the paper pools)."""
    if unit not in ("run", "decision"):
        raise ValueError(f"unit must be 'run' or 'decision', got {unit!r}")
    missing = [name for name in ERRORS if name not in results]
    if missing:
        raise ValueError(f"results lack {missing}")
    errors = results[list(ERRORS)]
    if thresholds is not None:
        errors = errors.sel(threshold=list(np.atleast_1d(thresholds)))
    if unit == "run":
        errors = errors.mean("decision")
    return errors.to_dataframe().reset_index()


def observations(data, value: str, group: str, min_size: int = 2) -> pd.DataFrame:
    """``data`` as a DataFrame with ``value`` and ``group`` checked: every group has at least
    ``min_size`` observations and no value is NaN."""
    frame = tidy_errors(data) if isinstance(data, xr.Dataset) else data
    for column in (value, group):
        if column not in frame:
            raise ValueError(f"no column {column!r}; the data have {list(frame.columns)}")
    nan = frame[value].isna()
    if nan.any():
        raise ValueError(f"{value} has {int(nan.sum())} NaN values; drop or fill them first")
    sizes = frame.groupby(group, sort=False)[value].size()
    small = sizes[sizes < min_size]
    if len(small):
        raise ValueError(
            f"every {group} needs at least {min_size} observations of {value}; "
            f"{dict(small)} have fewer"
        )
    return frame


def group_values(frame, value, group, names=None):
    """``{name: values}`` of ``value`` per ``group`` of ``frame``, in order of appearance or of
    ``names``."""
    present = list(dict.fromkeys(frame[group]))
    names = present if names is None else list(names)
    unknown = [n for n in names if n not in present]
    if unknown:
        raise ValueError(f"unknown {group} {unknown}; the data have {present}")
    return {n: frame.loc[frame[group] == n, value].to_numpy(float) for n in names}


def describe(data, values=ERRORS, group: str = "strategy") -> pd.DataFrame:
    """The paper's Table 1: mean, standard deviation, median, minimum and maximum of each value
    for each group (columns: group, value)."""
    frame = data if not isinstance(data, xr.Dataset) else tidy_errors(data)
    for value in values:
        observations(frame, value, group, min_size=1)
    table = frame.groupby(group, sort=False)[list(values)].agg(
        ["mean", "std", "median", "min", "max"]
    )
    table = table.stack(0, future_stack=True).rename_axis([group, "value"]).T
    return table.rename_axis("statistic")


class AnovaResult(NamedTuple):
    """A one-way ANOVA: degrees of freedom, mean squares between groups (the paper's MSC) and
    within (its MSE), the F statistic and its p-value."""

    df_between: float
    df_within: float
    ms_between: float
    ms_within: float
    f: float
    p: float


def anova_oneway(data, value: str, group: str = "strategy", groups=None) -> AnovaResult:
    """One-way ANOVA of ``value`` by ``group`` (restricted to ``groups`` if given), by OLS and
    statsmodels' ``anova_lm``."""
    import statsmodels.api as sm
    from statsmodels.formula.api import ols

    frame = observations(data, value, group)
    if groups is not None:
        group_values(frame, value, group, groups)
        frame = frame[frame[group].isin(list(groups))]
    if frame[group].nunique() < 2:
        raise ValueError(f"ANOVA needs at least 2 groups of {group}")
    model_frame = pd.DataFrame({"y": frame[value].to_numpy(float),
                                "g": frame[group].astype(str).to_numpy()})  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):  # no variance within: NaN
        table = sm.stats.anova_lm(ols("y ~ C(g)", data=model_frame).fit())
    between, within = table.iloc[0], table.iloc[1]
    return AnovaResult(float(between.df), float(within.df), float(between.mean_sq),
                       float(within.mean_sq), float(between.F),
                       float(between["PR(>F)"]))  # fmt: skip


def _pairs(frame, group, pairs):
    names = list(dict.fromkeys(frame[group]))
    return list(itertools.combinations(names, 2)) if pairs is None else [tuple(p) for p in pairs]


def pairwise_anova(data, values=ERRORS, group: str = "strategy", pairs=None,
                   alpha: float = PAPER_ALPHA) -> pd.DataFrame:  # fmt: skip
    """The paper's Tables 2-4: a one-way ANOVA for each pair of groups (all pairs by default)
    and value, with MSC/MSE, F, p and the decision at ``alpha``."""
    frame = data if not isinstance(data, xr.Dataset) else tidy_errors(data)
    rows = []
    for a, b in _pairs(frame, group, pairs):
        for value in values:
            r = anova_oneway(frame, value, group, groups=(a, b))
            decision = ("undefined (no variance)" if np.isnan(r.p)
                        else "reject H0" if r.p < alpha else "fail to reject H0")  # fmt: skip
            rows.append({"pair": f"{a} vs {b}", "value": value, "msc": r.ms_between,
                         "mse": r.ms_within, "f": r.f, "p": r.p, "alpha": alpha,
                         "decision": decision})  # fmt: skip
    return pd.DataFrame(rows)


def welch_anova(data, value: str, group: str = "strategy") -> AnovaResult:
    """Welch's one-way ANOVA, which does not assume equal variances (statsmodels); the mean
    squares are NaN (Welch's F is not their ratio)."""
    from statsmodels.stats.oneway import anova_oneway as oneway

    frame = observations(data, value, group)
    samples = list(group_values(frame, value, group).values())
    if len(samples) < 2:
        raise ValueError(f"ANOVA needs at least 2 groups of {group}")
    with np.errstate(divide="ignore", invalid="ignore"):  # a group without variance: NaN
        r = oneway(samples, use_var="unequal")
    return AnovaResult(float(r.df_num), float(r.df_denom), np.nan, np.nan, float(r.statistic),
                       float(r.pvalue))  # fmt: skip


def kruskal(data, value: str, group: str = "strategy") -> tuple[float, float]:
    """Kruskal-Wallis H test (ties corrected): ``(H, p)``."""
    frame = observations(data, value, group)
    samples = list(group_values(frame, value, group).values())
    if len(samples) < 2:
        raise ValueError(f"Kruskal-Wallis needs at least 2 groups of {group}")
    with np.errstate(divide="ignore", invalid="ignore"):  # all values tied: NaN
        result = stats.kruskal(*samples)
    return float(result.statistic), float(result.pvalue)


def tukey_hsd(data, value: str, group: str = "strategy", alpha: float = 0.05) -> pd.DataFrame:
    """Tukey's HSD for every pair (statsmodels): mean difference (second minus first), adjusted
    p, simultaneous confidence interval and whether it rejects at ``alpha``."""
    from statsmodels.stats.multicomp import pairwise_tukeyhsd

    frame = observations(data, value, group)
    with np.errstate(divide="ignore", invalid="ignore"):  # groups without variance: NaN
        r = pairwise_tukeyhsd(frame[value].to_numpy(float),
                              frame[group].astype(str).to_numpy(), alpha=alpha)  # fmt: skip
    table = pd.DataFrame(r.summary().data[1:], columns=r.summary().data[0])
    return table.rename(columns={"group1": "a", "group2": "b", "meandiff": "difference",
                                 "p-adj": "p", "lower": "low", "upper": "high"})  # fmt: skip


def games_howell(data, value: str, group: str = "strategy", alpha: float = 0.05) -> pd.DataFrame:
    """Games-Howell pairwise tests: Tukey's studentized range with Welch's standard errors and
    degrees of freedom, for unequal variances and sizes.

    Returns:
        one row per pair: ``difference`` (b - a), its standard error, ``t``, ``df``, ``p`` and a
        simultaneous ``low``-``high`` interval at ``1 - alpha``.
    """
    frame = observations(data, value, group)
    samples = group_values(frame, value, group)
    k = len(samples)
    rows = []
    for a, b in itertools.combinations(samples, 2):
        x, y = samples[a], samples[b]
        va, vb = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
        se = np.sqrt(va + vb)
        difference = y.mean() - x.mean()
        with np.errstate(divide="ignore", invalid="ignore"):  # no variance: NaN, not a warning
            df = (va + vb) ** 2 / (va**2 / (len(x) - 1) + vb**2 / (len(y) - 1))
            t = difference / se
        p = float(stats.studentized_range.sf(abs(t) * np.sqrt(2), k, df))
        half = stats.studentized_range.ppf(1 - alpha, k, df) * se / np.sqrt(2)
        rows.append({"a": a, "b": b, "difference": difference, "standard_error": se, "t": t,
                     "df": df, "p": p, "low": difference - half, "high": difference + half,
                     "reject": p < alpha})  # fmt: skip
    return pd.DataFrame(rows)


def eta_squared(data, value: str, group: str = "strategy", *, level: float = 0.95,
                n_boot: int = 1000, seed: int = 0) -> tuple[float, float, float]:  # fmt: skip
    """Eta squared (between-group share of the variance) and a percentile bootstrap interval at
    ``level``, resampling within groups: ``(eta2, low, high)``."""
    frame = observations(data, value, group)
    samples = list(group_values(frame, value, group).values())

    def eta2(groups):
        pooled = np.concatenate(groups)
        between = sum(len(g) * (g.mean() - pooled.mean()) ** 2 for g in groups)
        total = ((pooled - pooled.mean()) ** 2).sum()
        return between / total if total > 0 else 0.0

    rng = np.random.default_rng(seed)
    boot = [eta2([rng.choice(g, len(g)) for g in samples]) for _ in range(n_boot)]
    tail = (1 - level) / 2
    return eta2(samples), *np.quantile(boot, [tail, 1 - tail])


def cohens_d(data, value: str, group: str = "strategy", pairs=None,
             level: float = 0.95) -> pd.DataFrame:  # fmt: skip
    """Cohen's d for pairs of groups (``(mean_b - mean_a) / pooled s.d.``), with the normal
    approximation interval of Hedges and Olkin at ``level``."""
    frame = observations(data, value, group)
    z = stats.norm.ppf(0.5 + level / 2)
    rows = []
    for a, b in _pairs(frame, group, pairs):
        x, y = group_values(frame, value, group, (a, b)).values()
        n1, n2 = len(x), len(y)
        pooled = np.sqrt(((n1 - 1) * x.var(ddof=1) + (n2 - 1) * y.var(ddof=1)) / (n1 + n2 - 2))
        d = (y.mean() - x.mean()) / pooled if pooled > 0 else 0.0
        se = np.sqrt((n1 + n2) / (n1 * n2) + d**2 / (2 * (n1 + n2)))
        rows.append({"a": a, "b": b, "d": d, "low": d - z * se, "high": d + z * se})
    return pd.DataFrame(rows)


def run_means(results: xr.Dataset, value: str, strategies=None) -> xr.DataArray:
    """``value`` averaged over each run's decisions, ``[strategy, threshold, run]``, with runs
    matched by their key: where ``run_key`` differs between strategies (results put together
    from several experiments), only the runs whose key every strategy has are kept, in the
    first strategy's order.

    Raises:
        ValueError: no ``run_key`` (the runs cannot be paired), or no run shared by all.
    """
    if value not in results:
        raise ValueError(f"results lack {value!r}; they have {sorted(results.data_vars)}")
    if "run_key" not in results:
        raise ValueError("results have no run_key, so their runs cannot be paired; rerun them "
                         "with palpate.exploration.run_experiment")  # fmt: skip
    names = [str(s) for s in results.strategy.values] if strategies is None else list(strategies)
    unknown = set(names) - {str(s) for s in results.strategy.values}
    if unknown:
        raise ValueError(f"unknown strategies {sorted(unknown)}")
    means = results[value].sel(strategy=names).mean("decision")
    keys = results.run_key
    if "strategy" not in keys.dims:
        return means
    words = {name: [tuple(k) for k in keys.sel(strategy=name).values] for name in names}
    shared = set.intersection(*(set(w) for w in words.values()))
    order = [k for k in words[names[0]] if k in shared]
    if not order:
        raise ValueError(f"strategies {names} share no run key: their runs are not paired")
    where = {name: {k: i for i, k in enumerate(w)} for name, w in words.items()}
    columns = [means.sel(strategy=name).isel(run=[where[name][k] for k in order])
               .assign_coords(run=np.arange(len(order))) for name in names]  # fmt: skip
    return xr.concat(columns, "strategy")


def paired_comparison(results: xr.Dataset, value: str, a: str, b: str, level: float = 0.95,
                      *, n_resamples: int = 9999, seed: int = 0) -> pd.DataFrame:  # fmt: skip
    """Strategy ``a`` against ``b`` at each threshold, paired by run (`run_means`).

    The interval is a BCa bootstrap of the mean paired difference (``scipy.stats.bootstrap``,
    resampling runs). The p-value is the paired t-test's where the differences pass
    Shapiro-Wilk at `NORMALITY_ALPHA`, else the Wilcoxon signed-rank test's (which asks the
    differences to be symmetric, not normal: a difference of strategies on the same runs is
    symmetric under no effect); ``test`` says which. ``p_holm`` adjusts over thresholds (Holm).

    Returns:
        indexed by threshold: ``mean_difference`` (a minus b), ``median_difference`` (what the
        Wilcoxon test is about), ``ci_low``, ``ci_high`` (of the mean), ``p``, ``p_holm``,
        ``test`` and ``n`` (paired runs).
    """
    from statsmodels.stats.multitest import multipletests

    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    means = run_means(results, value, (a, b))
    if means.sizes["run"] < 3:
        raise ValueError(f"a paired comparison needs at least 3 runs, got {means.sizes['run']}")
    rng = np.random.default_rng(seed)
    rows = []
    for threshold in means.threshold.values:
        d = (means.sel(strategy=a) - means.sel(strategy=b)).sel(threshold=threshold).values
        rows.append({"threshold": float(threshold), **_paired(d, level, n_resamples, rng)})
    table = pd.DataFrame(rows).set_index("threshold")
    table["p_holm"] = multipletests(table.p.to_numpy(), method="holm")[1]
    return table[
        ["mean_difference", "median_difference", "ci_low", "ci_high", "p", "p_holm", "test", "n"]
    ]


def _paired(d: np.ndarray, level: float, n_resamples: int, rng) -> dict:
    """The mean of paired differences ``d`` with its bootstrap interval and test."""
    row = {
        "mean_difference": float(d.mean()),
        "median_difference": float(np.median(d)),
        "n": d.size,
    }
    if np.ptp(d) == 0:  # every run agrees: nothing to resample, no spread to test against
        p = 1.0 if d[0] == 0 else 0.0
        return {**row, "ci_low": float(d[0]), "ci_high": float(d[0]), "p": p, "test": "none"}
    # in batches of BOOTSTRAP_BATCH_VALUES: 10,000 runs resampled (and BCa's jackknife) at once
    # would take gigabytes; the batches draw the same resamples, so the interval is the same
    ci = stats.bootstrap((d,), np.mean, confidence_level=level, n_resamples=n_resamples,
                         batch=max(1, BOOTSTRAP_BATCH_VALUES // d.size), method="BCa",
                         random_state=rng).confidence_interval  # fmt: skip
    if stats.shapiro(d).pvalue >= NORMALITY_ALPHA:
        test, p = "t", stats.ttest_1samp(d, 0.0).pvalue
    else:
        test, p = "wilcoxon", stats.wilcoxon(d).pvalue
    return {**row, "ci_low": float(ci.low), "ci_high": float(ci.high), "p": float(p), "test": test}


def blocked_anova(results: xr.Dataset, value: str, strategies=None) -> pd.DataFrame:
    """The omnibus strategy x threshold ANOVA with run as a block: the two-way repeated-measures
    ANOVA (`rm_anova`) of run means, as the runs are paired.

    It assumes sphericity (no Greenhouse-Geisser correction), so read its p-values with the
    per-threshold `paired_comparison` beside them.
    """
    means = run_means(results, value, strategies).transpose("run", "strategy", "threshold")
    return rm_anova(means.values, ("strategy", "threshold"))


def rm_anova(y, factors=("a", "b")) -> pd.DataFrame:
    """Two-way repeated-measures ANOVA of a balanced design ``y`` ``[subject, a, b]``, each
    effect tested against its interaction with the subject (as statsmodels' ``AnovaRM``, whose
    dummy-coded fit takes 12 s at 100 subjects and 5 min at 300; these sums of squares are
    closed-form).

    Returns:
        a row per effect (``a``, ``b``, ``a:b``, named by ``factors``): ``f``, ``df_num``,
        ``df_den``, ``p``, and the mean squares ``ms`` and ``ms_error``.
    """
    y = np.asarray(y, float)
    if y.ndim != 3 or min(y.shape) < 2:
        raise ValueError(f"y must be [subject, a, b] with at least 2 of each, got {y.shape}")
    n, p, q = y.shape
    grand = y.mean()
    sub, a, b = y.mean((1, 2)), y.mean((0, 2)), y.mean((0, 1))
    sa, sb, ab = y.mean(2), y.mean(1), y.mean(0)
    effects = {
        factors[0]: (n * q * ((a - grand) ** 2).sum(), p - 1,
                     q * ((sa - sub[:, None] - a + grand) ** 2).sum()),
        factors[1]: (n * p * ((b - grand) ** 2).sum(), q - 1,
                     p * ((sb - sub[:, None] - b + grand) ** 2).sum()),
        f"{factors[0]}:{factors[1]}": (
            n * ((ab - a[:, None] - b + grand) ** 2).sum(), (p - 1) * (q - 1),
            ((y - sa[:, :, None] - sb[:, None, :] - ab + sub[:, None, None] + a[:, None]
              + b - grand) ** 2).sum()),
    }  # fmt: skip
    rows = []
    for name, (ss, df, ss_error) in effects.items():
        df_error = df * (n - 1)
        ms, ms_error = ss / df, ss_error / df_error
        with np.errstate(divide="ignore", invalid="ignore"):  # no error variance: NaN
            f = ms / ms_error
        rows.append({"effect": name, "f": f, "df_num": float(df), "df_den": float(df_error),
                     "p": float(stats.f.sf(f, df, df_error)), "ms": ms,
                     "ms_error": ms_error})  # fmt: skip
    return pd.DataFrame(rows).set_index("effect")


def paper_observations(results: xr.Dataset, runs_per_threshold: int = PAPER_RUNS_PER_THRESHOLD,
                       classes: ClassSpace = ClassSpace()) -> pd.DataFrame:  # fmt: skip
    """The paper's unit, as far as its Tables 1-4 let us infer it (docs/method.md): a run's mean
    error, the first ``runs_per_threshold`` runs at every threshold pooled (7 x 21 = 147 per
    strategy; the paper's are about 150), in classes: a tidy frame with `PAPER_VALUES`."""
    if not 1 <= runs_per_threshold <= results.sizes["run"]:
        raise ValueError(f"runs_per_threshold must be 1 to {results.sizes['run']} (the results' "
                         f"runs), got {runs_per_threshold}")  # fmt: skip
    frame = tidy_errors(results.isel(run=slice(runs_per_threshold)))
    frame[PAPER_VALUES[0]] = frame.pop("angle_error_deg") / classes.angle_step_deg
    frame[PAPER_VALUES[1]] = frame.pop("position_error_mm") / classes.position_step_mm
    return frame
