"""A sweep's report: per axis, the errors and reaction times of its values over thresholds (a
table and a figure) and a one-way ANOVA of the run means by the axis's values; per pair of
axes, the mean angle error of every combination."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from palpate.analysis.report import ReportWriter
from palpate.analysis.statistics import ERRORS, anova_oneway

__all__ = ["write_sweep_report"]

SHOWN = (*ERRORS, "taps", "lost")


def write_sweep_report(combined: xr.Dataset, out) -> Path:
    """Tables and figures of a sweep (`palpate.sweeps.sweep`'s dataset) in ``out``; returns the
    path of ``out/index.md``."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    axes = list(json.loads(combined.attrs["spec"])["axes"])
    if not axes:
        raise ValueError("the sweep has no axes: its report would compare nothing")
    # a run's decisions are not independent: runs are the unit
    runs = combined[[name for name in SHOWN if name in combined]].astype(float).mean("decision")
    w = ReportWriter(out)
    w.text(f"# Sweep over {', '.join(axes)}\n\n{combined.sizes['run']} runs of "
           f"{combined.sizes['decision']} decisions per cell and threshold; means over runs and "
           "the other axes.\n")  # fmt: skip
    for axis in axes:
        others = [a for a in axes if a != axis]
        w.text(f"## By {axis}\n")
        table = runs.mean(["run", *others]).to_dataframe().reset_index()
        w.table(f"by_{axis}", f"Means by {axis} and threshold", table, index=False)
        if runs.sizes[axis] > 1:
            frame = runs.mean("threshold").to_dataframe().reset_index()
            frame[axis] = frame[axis].astype(str)
            anova = pd.DataFrame([anova_oneway(frame, value, group=axis)._asdict()
                                  for value in ERRORS], index=list(ERRORS))  # fmt: skip
            w.table(f"anova_{axis}", f"One-way ANOVA by {axis}", anova.rename_axis("value"),
                    note="Of each run's mean over its decisions and the thresholds, the other "
                    "axes' cells pooled.\n\n")  # fmt: skip
        fig, panels = plt.subplots(1, 3, figsize=(11, 3.4), constrained_layout=True)
        for ax, name in zip(panels, ("angle_error_deg", "position_error_mm", "taps"), strict=True):
            mean = runs[name].mean(others) if others else runs[name]
            for value in combined[axis].values:
                curve = mean.sel({axis: value})
                se = curve.std("run", ddof=1) / np.sqrt(curve.sizes["run"])
                ax.errorbar(combined.threshold, curve.mean("run"), yerr=2 * se, fmt="o-", ms=3,
                            capsize=2, label=f"{axis} = {value}")  # fmt: skip
            ax.set_xlabel("belief threshold")
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
        panels[0].legend(fontsize=7)
        w.figure(f"by_{axis}.png", f"By {axis} (2 s.e. over runs)", fig)
    for first, second in itertools.combinations(axes, 2):
        others = [a for a in axes if a not in (first, second)]
        grid = runs.angle_error_deg.mean(["run", "threshold", *others]).to_pandas()
        grid.columns = [f"{second} = {c}" for c in grid.columns]
        w.table(f"angle_error_{first}_x_{second}", f"Mean angle error (deg), {first} x {second}",
                grid)  # fmt: skip
    index = out / "index.md"
    index.write_text("\n".join(w.sections) + "\n")
    return index
