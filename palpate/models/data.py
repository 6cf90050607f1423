"""The tap data format: what a dataset holds, and its validation.

A dataset holds one collection as recorded: ``taps[orientation, step, sample, taxel]`` of raw
uint8 counts, with coordinates ``orientation_deg``, ``displacement_mm``, ``sample`` and ``taxel``,
matching a `ClassSpace` (its angle classes and displacement steps).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from palpate.models.classes import ClassSpace

__all__ = ["COORDS", "DIMS", "N_SAMPLES", "N_TAXELS", "DatasetError", "validate"]

DIMS = ("orientation", "step", "sample", "taxel")
COORDS = {"orientation": "orientation_deg", "step": "displacement_mm",
          "sample": "sample", "taxel": "taxel"}  # fmt: skip
N_SAMPLES, N_TAXELS = 100, 12


class DatasetError(ValueError):
    """A dataset that is not what palpate expects; the message lists every problem found."""


def validate(ds: xr.Dataset, classes: ClassSpace = ClassSpace(), *, source: str = "dataset"):
    """Check a dataset against the format and the class space; raise `DatasetError` if wrong."""
    problems = _problems(ds, classes)
    if problems:
        raise DatasetError(f"{source} is not a valid tap dataset:\n- " + "\n- ".join(problems))


def _problems(ds: xr.Dataset, classes: ClassSpace) -> list[str]:
    if "taps" not in ds.data_vars:
        return [f"no variable 'taps' (found: {sorted(ds.data_vars) or 'none'})"]
    taps = ds["taps"]
    if taps.dims != DIMS:
        return [f"taps has dims {taps.dims}, expected {DIMS}"]
    problems = []
    expected = {"orientation": classes.n_angles,
                "step": classes.n_positions * classes.steps_per_position,
                "sample": N_SAMPLES, "taxel": N_TAXELS}  # fmt: skip
    for dim, size in expected.items():
        if taps.sizes[dim] != size:
            problems.append(f"dim '{dim}' has size {taps.sizes[dim]}, expected {size}")
    values = taps.values
    if values.dtype != np.uint8:
        problems.append(f"taps has dtype {values.dtype}, expected uint8 raw counts")
        if np.issubdtype(values.dtype, np.number):
            nans = int(np.isnan(values).sum()) if np.issubdtype(values.dtype, np.floating) else 0
            if nans:
                problems.append(f"taps holds {nans} NaN values")
            finite = values[np.isfinite(values)] if nans else values
            if finite.size and (finite.min() < 0 or finite.max() > 255):
                problems.append(
                    f"taps ranges over [{finite.min():g}, {finite.max():g}], expected 0-255"
                )
    for dim, name in COORDS.items():
        if name not in ds.coords:
            problems.append(f"missing coordinate '{name}' on dim '{dim}'")
            continue
        coord = ds.coords[name]
        if coord.dims != (dim,):
            problems.append(f"coordinate '{name}' has dims {coord.dims}, expected ('{dim}',)")
            continue
        c = np.asarray(coord.values, float)
        if np.isnan(c).any():
            problems.append(f"coordinate '{name}' holds NaN")
        elif c.size > 1 and not (np.diff(c) > 0).all():
            problems.append(f"coordinate '{name}' is not strictly increasing")
    if not problems:
        problems += _spacing_problems(ds, classes)
    return problems


def _spacing_problems(ds: xr.Dataset, classes: ClassSpace) -> list[str]:
    problems = []
    for name, expected in (("orientation_deg", classes.angles_deg),
                           ("displacement_mm", classes.displacements_mm)):  # fmt: skip
        got = ds.coords[name].values
        if not np.allclose(got, expected, atol=1e-6):
            problems.append(
                f"coordinate '{name}' runs {got[0]:g}..{got[-1]:g} in steps of "
                f"{got[1] - got[0]:g}, expected {expected[0]:g}..{expected[-1]:g} in steps of "
                f"{expected[1] - expected[0]:g}"
            )
    return problems
