"""palpate's results next to the paper's (Figures 5, 7 and 8) and the decisions lost off the
band."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pandas as pd
import xarray as xr

__all__ = ["ANCHORS", "PAPER", "Anchor", "lost_summary", "next_to_paper"]


class Anchor(NamedTuple):
    """A number read off the paper's Figure 5 (active perception, mean over the task)."""

    threshold: float
    value: str  # a variable of the results
    paper: float
    floor: float  # added to both sides of a log ratio, so a zero error is finite
    where: str


ANCHORS = (
    Anchor(0.0, "angle_error_deg", 43.0, 0.5, "Figure 5A, beta ~ 0"),
    Anchor(0.0, "position_error_mm", 7.5, 0.05, "Figure 5B, beta ~ 0"),
    Anchor(0.0, "taps", 1.0, 0.0, "Figure 5C-D, beta ~ 0"),
    Anchor(0.99, "angle_error_deg", 5.0, 0.5, "Figure 5A, beta = 0.99"),
    Anchor(0.99, "position_error_mm", 0.18, 0.05, "Figure 5B, beta = 0.99"),
    # one reaction time per decision serves both of the paper's
    Anchor(0.99, "taps", 5.0, 0.0, "Figure 5C, beta = 0.99: angle decisions"),
    Anchor(0.99, "taps", 8.0, 0.0, "Figure 5D, beta = 0.99: position decisions"),
)

# (figure, strategy, threshold or None for the best, quantity, the paper's value, where it says so)
PAPER = (
    *(("5", "active", a.threshold, a.value, a.paper, a.where) for a in ANCHORS),
    ("5", "active", 0.5, "angle_error_deg", np.nan, "Figure 5A: between, gradual and smooth"),
    ("7", "weighted_prior", None, "angle_error_deg", 2.8, "Figure 7A: best, at beta = 0.5"),
    ("7", "weighted_prior", None, "taps", 1.0, "Figure 7C: about 1 tap at its best angle"),
    ("8", "weighted_posterior", None, "angle_error_deg", 5.0, "Figure 8A: best, at beta = 0.2"),
)


def _means(results: xr.Dataset) -> xr.Dataset:
    return results[["angle_error_deg", "position_error_mm", "taps"]].mean(("run", "decision"))


def next_to_paper(results: xr.Dataset) -> pd.DataFrame:
    """The paper's numbers (`PAPER`) beside palpate's, for the strategies ``results`` holds.

    A row at a threshold reads the mean over runs and decisions at the threshold nearest it; a
    row for a strategy's best reads the threshold of its smallest mean angle error, and gives
    the taps there.
    """
    means = _means(results)
    strategies = {str(s) for s in results.strategy.values}
    rows = []
    for figure, strategy, threshold, value, paper, where in PAPER:
        if strategy not in strategies:
            continue
        m = means.sel(strategy=strategy)
        if threshold is None:
            i = int(np.argmin(m.angle_error_deg.values))
            at = float(m.threshold[i])
            palpate = float(m[value].isel(threshold=i))
        else:
            at = float(m.threshold.sel(threshold=threshold, method="nearest"))
            palpate = float(m[value].sel(threshold=at))
        rows.append({"figure": figure, "strategy": strategy, "threshold": at, "value": value,
                     "paper": paper, "palpate": palpate, "where": where})  # fmt: skip
    return pd.DataFrame(rows)


def lost_summary(results: xr.Dataset) -> pd.DataFrame:
    """Per strategy and threshold: the fractions of decisions lost off the band (``lost``) and
    ended at ``max_taps`` below the threshold (``capped``), and the mean errors over all
    decisions (the paper's) beside those over decisions on the band and over those that crossed
    the threshold (``_decided``)."""
    subsets = {"on_band": ~results.lost.astype(bool), "decided": results.decided.astype(bool)}
    mean = ("run", "decision")
    table = xr.Dataset({"lost": results.lost.astype(float).mean(mean),
                        "capped": 1.0 - results.decided.astype(float).mean(mean)})  # fmt: skip
    for name in ("angle_error_deg", "position_error_mm"):
        table[name] = results[name].mean(mean)
        for subset, keep in subsets.items():
            table[f"{name}_{subset}"] = results[name].where(keep).mean(mean)
    table["taps"] = results.taps.mean(mean)
    return table.to_dataframe().reset_index()
