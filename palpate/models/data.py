"""The tap data format: what a dataset holds, and its validation.

A dataset holds one collection as recorded: ``taps[orientation, step, sample, taxel]`` of raw
uint8 counts, with coordinates ``orientation_deg``, ``displacement_mm``, ``sample`` and ``taxel``,
matching a `ClassSpace` (its angle classes and displacement steps).

A live session records its taps as they come instead: ``taps[tap, sample, taxel]``, with each
tap's table position ``x_mm``, ``y_mm`` and ``decision`` (the decision it served), all ``[tap]``.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from palpate.models.classes import ClassSpace

__all__ = [
    "COORDS",
    "DIMS",
    "KINDS",
    "N_SAMPLES",
    "N_TAXELS",
    "SESSION_DIMS",
    "DatasetError",
    "kind_of",
    "validate",
]

DIMS = ("orientation", "step", "sample", "taxel")
COORDS = {"orientation": "orientation_deg", "step": "displacement_mm",
          "sample": "sample", "taxel": "taxel"}  # fmt: skip
N_SAMPLES, N_TAXELS = 100, 12
SESSION_DIMS = ("tap", "sample", "taxel")
SESSION_VARIABLES = ("x_mm", "y_mm", "decision")
KINDS = ("collection", "session")


class DatasetError(ValueError):
    """A dataset that is not what palpate expects; the message lists every problem found."""


def kind_of(ds: xr.Dataset) -> str:
    """ "session" if ``ds`` holds taps as a live session records them, else "collection"."""
    return "session" if "taps" in ds.data_vars and ds["taps"].dims[:1] == ("tap",) else "collection"


def validate(ds: xr.Dataset, classes: ClassSpace = ClassSpace(), *, source: str = "dataset",
             kind: str = "collection"):  # fmt: skip
    """Check a dataset of ``kind`` (one of `KINDS`) against the format and, for a collection,
    the class space; raise `DatasetError` listing what is wrong."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    problems = _problems(ds, classes) if kind == "collection" else _session_problems(ds)
    if problems:
        raise DatasetError(f"{source} is not a valid tap {kind}:\n- " + "\n- ".join(problems))


def _session_problems(ds: xr.Dataset) -> list[str]:
    if "taps" not in ds.data_vars:
        return [f"no variable 'taps' (found: {sorted(ds.data_vars) or 'none'})"]
    if ds["taps"].dims != SESSION_DIMS:
        return [f"taps has dims {ds['taps'].dims}, expected {SESSION_DIMS}"]
    problems = _tap_problems(ds["taps"], {"sample": N_SAMPLES, "taxel": N_TAXELS})
    for name in SESSION_VARIABLES:
        if name not in ds.variables:
            problems.append(f"missing variable '{name}'")
        elif ds[name].dims != ("tap",):
            problems.append(f"'{name}' has dims {ds[name].dims}, expected ('tap',)")
    return problems


def _tap_problems(taps: xr.DataArray, expected: dict) -> list[str]:
    """Sizes, dtype and range of the ``taps`` variable."""
    problems = []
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
    return problems


def _problems(ds: xr.Dataset, classes: ClassSpace) -> list[str]:
    if "taps" not in ds.data_vars:
        return [f"no variable 'taps' (found: {sorted(ds.data_vars) or 'none'})"]
    taps = ds["taps"]
    if taps.dims != DIMS:
        return [f"taps has dims {taps.dims}, expected {DIMS}"]
    expected = {"orientation": classes.n_angles,
                "step": classes.n_positions * classes.steps_per_position,
                "sample": N_SAMPLES, "taxel": N_TAXELS}  # fmt: skip
    problems = _tap_problems(taps, expected)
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
