"""Figures drawn from datasets and results."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # figures are written to files; never needs a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from palpate.world.objects import outline  # noqa: E402

__all__ = [
    "adaptive_strategies",
    "plot_adaptation",
    "plot_calibration",
    "plot_errors",
    "plot_paths",
    "plot_ppc",
    "plot_taxel_pressures",
    "tap_pressure",
]


def tap_pressure(taps: xr.DataArray, n_rest: int = 5) -> xr.DataArray:
    """Pressure of each taxel in a tap, in counts below its rest level, ``[..., taxel]``.

    The rest level is the median of a tap's first ``n_rest`` samples (before contact); the
    pressure is the mean drop below it over the tap.
    """
    counts = taps.astype(float)
    rest = counts.isel(sample=slice(0, n_rest)).median("sample")
    return (rest - counts).clip(min=0).mean("sample")


def plot_taxel_pressures(ds: xr.Dataset, orientations_deg=(0.0, 80.0, 160.0)) -> plt.Figure:
    """The paper's Figure 3: normalised taxel pressure along the band for a few orientations,
    of a collection (a live session's taps lie along no band: ValueError)."""
    if "orientation_deg" not in ds.variables or "displacement_mm" not in ds.variables:
        raise ValueError("the dataset is not a collection along the band (orientation x step); "
                         "a live session's taps.nc has no band to draw")  # fmt: skip
    missing = [o for o in orientations_deg if o not in ds.orientation_deg.values]
    if missing:
        raise ValueError(
            f"orientations_deg {missing} are not in the dataset (it has "
            f"{ds.orientation_deg.values[0]:g}..{ds.orientation_deg.values[-1]:g})"
        )
    taps = ds["taps"].swap_dims(orientation="orientation_deg")
    pressure = tap_pressure(taps.sel(orientation_deg=list(orientations_deg)))
    pressure = pressure / max(float(pressure.max()), 1e-9)
    d = ds.displacement_mm.values
    fig, axes = plt.subplots(len(orientations_deg), 1, figsize=(7, 1.9 * len(orientations_deg)),
                             sharex=True, squeeze=False, constrained_layout=True)  # fmt: skip
    for ax, o in zip(axes[:, 0], orientations_deg, strict=True):
        image = ax.imshow(
            pressure.sel(orientation_deg=o).transpose("taxel", "step").values,
            aspect="auto", origin="lower", cmap="viridis", vmin=0, vmax=1,
            extent=(d[0], d[-1] + (d[1] - d[0]), -0.5, ds.sizes["taxel"] - 0.5),
        )  # fmt: skip
        ax.set_yticks(range(0, ds.sizes["taxel"], 2))
        ax.set_ylabel("taxel")
        ax.set_title(f"orientation {o:g} deg", fontsize=9)
        ax.axvline(ds.attrs.get("edge_mm", np.nan), color="w", lw=0.8, ls="--")
    axes[-1, 0].set_xlabel("displacement along the radius (mm): flat surface -> edge -> air")
    fig.colorbar(image, ax=axes[:, 0], label="normalised pressure")
    return fig


def _curves(results: xr.Dataset):
    """Per strategy and threshold: mean errors and mean reaction time."""
    return results[["angle_error_deg", "position_error_mm", "taps"]].mean(("run", "decision"))


_ERROR_ROWS = (
    ("angle_error_deg", "angle error (deg)"),
    ("position_error_mm", "position error (mm)"),
)


def plot_errors(results: xr.Dataset, strategies=None, title: str | None = None) -> plt.Figure:
    """The paper's Figures 5, 7 and 8: angle and position errors against the belief threshold
    and against the reaction time (mean taps per decision), one curve per strategy (all of
    ``results``' unless ``strategies`` names some)."""
    if strategies is not None:
        results = results.sel(strategy=list(strategies))
    curves = _curves(results)
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5), constrained_layout=True)
    for strategy in curves.strategy.values:
        c = curves.sel(strategy=strategy)
        for row, (name, label) in enumerate(_ERROR_ROWS):
            axes[row, 0].plot(c.threshold, c[name], "o-", ms=3, label=strategy)
            axes[row, 1].plot(c.taps, c[name], "o-", ms=3, label=strategy)
            axes[row, 0].set_ylabel(label)
    axes[1, 0].set_xlabel("belief threshold")
    axes[1, 1].set_xlabel("reaction time (mean taps per decision)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    axes[0, 0].legend()
    fig.suptitle(title or "Errors against threshold and reaction time (mean over runs and "
                 "decisions)")  # fmt: skip
    return fig


def adaptive_strategies(results: xr.Dataset) -> list[str]:
    """The strategies of ``results`` that adapted at least once (an alpha that is not NaN)."""
    adapted = results.alpha.notnull().any([d for d in results.alpha.dims if d != "strategy"])
    return [str(s) for s in results.strategy.values[adapted.values]]


def plot_adaptation(results: xr.Dataset) -> plt.Figure:
    """The paper's Figure 9: per adaptive strategy (a row each), the forward model's accuracy
    (the fraction of runs whose prediction was the true angle class) and the mean confidence
    alpha, against the decision, one curve per threshold."""
    adaptive = adaptive_strategies(results)
    if not adaptive:
        raise ValueError("the results hold no adaptive strategy (every alpha is NaN)")
    fig, axes = plt.subplots(len(adaptive), 2, figsize=(10, 3.4 * len(adaptive)), squeeze=False,
                             sharex=True, constrained_layout=True)  # fmt: skip
    colours = plt.get_cmap("viridis")(np.linspace(0, 1, results.sizes["threshold"]))
    for row, strategy in zip(axes, adaptive, strict=True):
        sel = results.sel(strategy=strategy)
        curves = (("prediction_correct", "forward-model accuracy"), ("alpha", "confidence alpha"))
        for ax, (name, label) in zip(row, curves, strict=True):
            mean = sel[name].mean("run")
            for colour, threshold in zip(colours, results.threshold.values, strict=True):
                ax.plot(mean.decision, mean.sel(threshold=threshold), color=colour, lw=0.9,
                        label=f"{threshold:g}")  # fmt: skip
            ax.set_ylim(-0.02, 1.02)
            ax.set_ylabel(label)
            ax.set_title(strategy, fontsize=9)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("decision")
    axes[0, 1].legend(title="beta", fontsize=6, ncol=3, loc="lower right")
    fig.suptitle("Forward model and confidence over the run (mean over runs)")
    return fig


def plot_paths(results: xr.Dataset, contour, thresholds=(0.0, 0.5, 0.99), n_runs: int = 3,
               strategy: str | None = None) -> plt.Figure:  # fmt: skip
    """The paper's Figure 6: the sensor's path around the object at a few thresholds."""
    strategy = results.strategy.values[0] if strategy is None else strategy
    available = results.threshold.values
    chosen = [available[np.argmin(np.abs(available - t))] for t in thresholds]
    edge = outline(contour)
    fig, axes = plt.subplots(1, len(chosen), figsize=(4.2 * len(chosen), 4.4),
                             constrained_layout=True, squeeze=False)  # fmt: skip
    for ax, threshold in zip(axes[0], chosen, strict=True):
        ax.fill(edge[:, 0], edge[:, 1], color="0.85", label="object")
        sel = results.sel(strategy=strategy, threshold=threshold)
        for run in range(min(n_runs, sel.sizes["run"])):
            path = sel.isel(run=run)
            ax.plot(path.x_mm, path.y_mm, ".-", ms=2, lw=0.8)
            if "lost" in path:
                lost = path.lost.values.astype(bool)
                ax.plot(path.x_mm.values[lost], path.y_mm.values[lost], "x", color="C3", ms=4,
                        label="lost (off the band)" if run == 0 else None)  # fmt: skip
        errors = sel[["angle_error_deg", "taps"]].mean()
        lost = f", {float(sel.lost.mean()):.0%} lost" if "lost" in sel else ""
        ax.set_title(f"beta = {threshold:g}: {float(errors.angle_error_deg):.1f} deg, "
                     f"{float(errors.taps):.1f} taps{lost}", fontsize=9)  # fmt: skip
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
    axes[0, 0].set_ylabel("y (mm)")
    if "lost" in results:
        axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Contour following ({strategy}): {n_runs} runs per threshold")
    return fig


def plot_calibration(curves: xr.Dataset, anchors) -> plt.Figure:
    """Active perception in the calibrated world (`palpate.analysis.calibration.measure`: mean
    and standard error over runs) against the threshold, with the paper's Figure 5 anchors."""
    names = (("angle_error_deg", "angle error (deg)"), ("position_error_mm", "position error (mm)"),
             ("taps", "reaction time (taps)"))  # fmt: skip
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), constrained_layout=True)
    for ax, (name, label) in zip(axes, names, strict=True):
        mean, se = curves[name].sel(stat="mean"), curves[name].sel(stat="se")
        ax.errorbar(mean.threshold, mean, yerr=2 * se, fmt="o-", ms=3, capsize=2,
                    label="palpate (2 s.e.)")  # fmt: skip
        points = [(a.threshold, a.paper) for a in anchors if a.value == name]
        ax.plot(*zip(*points, strict=True), "s", color="C3", label="paper, Figure 5")
        ax.set_xlabel("belief threshold")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Active perception in the calibrated world against the paper's anchors")
    return fig


def plot_ppc(checks: dict, labels: dict | None = None) -> plt.Figure:
    """Posterior predictive checks: for each value (``checks``: value ->
    `palpate.analysis.bayes.posterior_predictive_check` table), the observed mean and tail of
    each strategy's run means against threshold (points), over the central interval of the
    replicates' (bands); failed checks circled."""
    labels = labels or {}
    fig, axes = plt.subplots(2, len(checks), figsize=(5.2 * len(checks), 6.2), squeeze=False,
                             sharex=True, constrained_layout=True)  # fmt: skip
    for column, (value, table) in enumerate(checks.items()):
        frame = table.reset_index()
        for row, statistic in enumerate(("mean", "tail")):
            ax = axes[row, column]
            for i, (strategy, rows) in enumerate(frame.groupby("strategy", sort=False)):
                colour, band = f"C{i}", (rows[f"{statistic}_low"], rows[f"{statistic}_high"])
                ax.fill_between(rows.threshold, *band, color=colour, alpha=0.2, lw=0)
                ax.plot(rows.threshold, rows[statistic], "o", ms=3, color=colour,
                        label=strategy)  # fmt: skip
                failed = rows[~rows.passes]
                ax.plot(failed.threshold, failed[statistic], "o", ms=9, mfc="none", color="k")
            ax.set_ylabel(f"{statistic} of run means, {labels.get(value, value)}", fontsize=8)
            ax.set_xlabel("belief threshold" if row else "")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Posterior predictive checks: observed (points) within the replicates' central "
                 "interval (bands); circled where not", fontsize=10)  # fmt: skip
    return fig
