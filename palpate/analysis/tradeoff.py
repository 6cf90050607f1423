"""The accuracy / reaction-time trade-off of strategies, read off experiment results."""

from __future__ import annotations

import numpy as np
import pandas as pd
import xarray as xr

__all__ = ["excess_error", "taps_to_reach"]


def taps_to_reach(results: xr.Dataset, reference: str = "active",
                  error: str = "angle_error_deg") -> pd.DataFrame:  # fmt: skip
    """The reaction time each strategy needs to be as accurate as ``reference`` at its best.

    The target is the reference's smallest mean ``error`` over thresholds plus twice its
    standard error over runs (what counts as noise). For each strategy: the threshold with the
    fewest mean taps whose mean error is within the target, or NaN where none is.

    Returns:
        one row per strategy: ``target``, ``threshold``, ``taps`` and ``error`` there.
    """
    if reference not in results.strategy.values:
        raise ValueError(f"reference {reference!r} is not among {list(results.strategy.values)}")
    per_run = results[[error, "taps"]].mean("decision")  # [strategy, threshold, run]
    means = per_run.mean("run")
    ref = per_run.sel(strategy=reference)[error]
    best = int(np.argmin(ref.mean("run").values))
    spread = ref.isel(threshold=best).std(ddof=1) / np.sqrt(ref.sizes["run"])
    target = float(ref.mean("run").isel(threshold=best) + 2 * np.nan_to_num(spread))
    rows = []
    for strategy in results.strategy.values:
        m = means.sel(strategy=strategy)
        reached = np.flatnonzero(m[error].values <= target)
        row = {"strategy": strategy, "target": target, "threshold": np.nan, "taps": np.nan,
               error: np.nan}  # fmt: skip
        if reached.size:
            i = reached[np.argmin(m.taps.values[reached])]
            row.update(threshold=float(m.threshold[i]), taps=float(m.taps[i]),
                       **{error: float(m[error][i])})  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows).set_index("strategy")


def excess_error(results: xr.Dataset, reference: str = "active",
                 error: str = "angle_error_deg", z: float = 3.0) -> pd.DataFrame:  # fmt: skip
    """How much worse than ``reference`` each strategy is at each threshold, against noise.

    Runs are the independent units: the difference of the mean ``error`` of runs, and its
    standard error from the two strategies' run-to-run spreads.

    Returns:
        one row per strategy and threshold: ``excess`` (positive: worse than the reference),
        ``standard_error`` and ``worse`` (``excess > z * standard_error``).
    """
    if reference not in results.strategy.values:
        raise ValueError(f"reference {reference!r} is not among {list(results.strategy.values)}")
    per_run = results[error].mean("decision")  # [strategy, threshold, run]
    n = per_run.sizes["run"]
    if n < 2:
        raise ValueError("excess_error needs at least 2 runs for a standard error")
    ref = per_run.sel(strategy=reference)
    excess = per_run.mean("run") - ref.mean("run")
    standard_error = np.sqrt((per_run.var("run", ddof=1) + ref.var("run", ddof=1)) / n)
    table = xr.Dataset({"excess": excess, "standard_error": standard_error})
    table["worse"] = table.excess > z * table.standard_error
    return table.drop_sel(strategy=reference).to_dataframe()
