"""The data collection procedure of the paper (section 3.3), written once for any `Platform`.

For each orientation around a circular stimulus, the sensor taps along the radius from the flat
surface across the edge to air. On the simulated platform this builds the default datasets; on a
real platform the same code collects real data.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from palpate.models.classes import ClassSpace
from palpate.world.objects import Circle
from palpate.world.protocols import Platform

__all__ = ["ENCODING", "collect", "collection_dataset", "collection_plan"]

ENCODING = "iCub MTB raw counts: 8-bit, about 244 with no load, lower under more pressure"


def collection_plan(stimulus: Circle, classes: ClassSpace = ClassSpace()) -> np.ndarray:
    """Where the procedure taps: ``[orientation, step, xy]`` table positions, from the flat
    surface across the edge of ``stimulus`` to air, along the radius at every angle class."""
    return np.array(
        [[stimulus.point(a, d - classes.edge_mm) for d in classes.displacements_mm]
         for a in classes.angles_deg]
    )  # fmt: skip


def collect(
    platform: Platform,
    stimulus: Circle,
    classes: ClassSpace = ClassSpace(),
    *,
    sample_rate_hz: float = 50.0,
    attrs: dict | None = None,
    progress: bool = True,
) -> xr.Dataset:
    """Tap every (orientation, step) of the class space's band around ``stimulus``.

    Args:
        platform: moves and taps; every target is checked against its workspace before the first
            move, so a stimulus placed too near the limits fails before any tap.
        stimulus: where the object lies on the table (for a real rig: as measured).
        classes: orientations (its angle classes) and displacement steps to record.
        sample_rate_hz: the sensor's sampling rate, recorded in the attributes.
        attrs: extra attributes to record (the seed, the rig, ...).
        progress: show a progress bar.

    Returns:
        the dataset of `collection_dataset`.
    """
    targets = collection_plan(stimulus, classes)
    for x, y in targets.reshape(-1, 2):
        platform.workspace.check(x, y)

    taps = None
    with tqdm(total=targets.shape[0] * targets.shape[1], desc="tapping", unit="tap",
              disable=not progress) as bar:  # fmt: skip
        for i, row in enumerate(targets):
            for j, (x, y) in enumerate(row):
                platform.move_to(x, y)
                tap = platform.tap()
                if taps is None:
                    taps = np.empty(targets.shape[:2] + tap.shape, np.uint8)
                taps[i, j] = tap
            bar.update(len(row))
    attrs = {"stimulus": repr(stimulus), "platform": repr(platform), **(attrs or {})}
    return collection_dataset(taps, targets, classes, sample_rate_hz=sample_rate_hz, attrs=attrs)


def collection_dataset(taps: np.ndarray, targets: np.ndarray, classes: ClassSpace, *,
                       sample_rate_hz: float, attrs: dict) -> xr.Dataset:  # fmt: skip
    """The dataset of design.md from taps ``[orientation, step, sample, taxel]`` (uint8) taken at
    ``targets`` (`collection_plan`): ``taps`` with coordinates ``orientation_deg``,
    ``displacement_mm``, ``sample`` and ``taxel``, and the table position of every tap in
    ``x_mm`` and ``y_mm`` ``[orientation, step]``."""
    return xr.Dataset(
        {
            "taps": (("orientation", "step", "sample", "taxel"), np.asarray(taps, np.uint8)),
            "x_mm": (("orientation", "step"), targets[..., 0]),
            "y_mm": (("orientation", "step"), targets[..., 1]),
        },
        coords={
            "orientation_deg": ("orientation", classes.angles_deg),
            "displacement_mm": ("step", classes.displacements_mm),
            "sample": ("sample", np.arange(taps.shape[2])),
            "taxel": ("taxel", np.arange(taps.shape[3])),
        },
        attrs={
            "encoding": ENCODING,
            "sample_rate_hz": sample_rate_hz,
            "edge_mm": classes.edge_mm,
            **attrs,
        },
    )
