"""Figures drawn from datasets and results."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # figures are written to files; never needs a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

__all__ = ["plot_taxel_pressures", "tap_pressure"]


def tap_pressure(taps: xr.DataArray, n_rest: int = 5) -> xr.DataArray:
    """Pressure of each taxel in a tap, in counts below its rest level, ``[..., taxel]``.

    The rest level is the median of a tap's first ``n_rest`` samples (before contact); the
    pressure is the mean drop below it over the tap.
    """
    counts = taps.astype(float)
    rest = counts.isel(sample=slice(0, n_rest)).median("sample")
    return (rest - counts).clip(min=0).mean("sample")


def plot_taxel_pressures(ds: xr.Dataset, orientations_deg=(0.0, 80.0, 160.0)) -> plt.Figure:
    """The paper's Figure 3: normalised taxel pressure along the band for a few orientations."""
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
