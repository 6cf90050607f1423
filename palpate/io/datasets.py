"""Datasets of taps: netCDF files (h5netcdf) validated on load, and the built-in simulated pair.

The format itself, and its validation, is `palpate.models.data`: a collection (the grid of
orientations and steps) or a live session's taps, each file saying which by its dims.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import h5py
import jax
import numpy as np
import platformdirs
import xarray as xr

from palpate.io.collection import collection_dataset, collection_plan
from palpate.io.files import write_atomic
from palpate.models.classes import ClassSpace
from palpate.models.data import DatasetError, kind_of, validate
from palpate.world.fingertip import FingertipParams, FingertipSession, draw_session, simulate_taps
from palpate.world.objects import Circle

__all__ = [
    "SPLITS",
    "DatasetError",
    "cached_path",
    "compilation_cache_dir",
    "default",
    "describe",
    "load",
    "read_netcdf",
    "refuse_foreign_storage",
    "save",
    "session",
    "simulate",
    "validate",
]

SPLITS = ("train", "test")
# Bump when the simulator changes in a way its parameters do not show, to invalidate caches.
SIMULATOR_VERSION = 2


def save(ds: xr.Dataset, path: str | os.PathLike, classes: ClassSpace = ClassSpace()) -> Path:
    """Validate and write ``ds`` as netCDF (h5netcdf, compressed); returns the path."""
    path = Path(path)
    validate(ds, classes, source=f"dataset to save at {path}", kind=kind_of(ds))
    path.parent.mkdir(parents=True, exist_ok=True)
    encoding = {"taps": {"zlib": True, "complevel": 4}}
    return write_atomic(path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding))


def load(path: str | os.PathLike, classes: ClassSpace = ClassSpace()) -> xr.Dataset:
    """Read and validate a dataset (a collection, or a live session's taps);
    `DatasetError` says exactly what is wrong."""
    ds = read_netcdf(path, "no dataset at {path}")
    validate(ds, classes, source=str(path), kind=kind_of(ds))
    return ds


def read_netcdf(path: str | os.PathLike, missing: str, lazy: bool = False) -> xr.Dataset:
    """The netCDF file at ``path``, read whole, or opened with each variable read from the file
    whenever used (``lazy``: for files larger than memory should hold): FileNotFoundError
    (``missing``, formatted with the path) where there is none, `DatasetError` where it is no
    netCDF/HDF5 file or keeps data outside itself (`refuse_foreign_storage`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(missing.format(path=path))
    try:
        refuse_foreign_storage(path)
        if lazy:
            return xr.open_dataset(path, engine="h5netcdf", cache=False)
        return xr.load_dataset(path, engine="h5netcdf")
    except OSError as error:
        raise DatasetError(f"{path} is not a netCDF/HDF5 file: {error}") from error


def refuse_foreign_storage(path: Path) -> None:
    """DatasetError if a variable of the HDF5 file keeps its data elsewhere (external storage,
    a virtual dataset, an external link): reading it would read another file of this machine."""
    foreign = []

    def visit_link(name, link):
        if isinstance(link, h5py.ExternalLink):
            foreign.append(f"{name} (an external link)")

    def visit(name, item):
        if isinstance(item, h5py.Dataset) and (item.external or item.is_virtual):
            foreign.append(name)

    with h5py.File(path, "r") as file:
        file.visititems_links(visit_link)
        if not foreign:  # visiting the items would open an external link's file
            file.visititems(visit)
    if foreign:
        raise DatasetError(f"{path} keeps data outside itself (external storage or virtual "
                           f"datasets: {', '.join(foreign)}); refused")  # fmt: skip


def _split_key(seed: int, split: str):
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return jax.random.fold_in(jax.random.PRNGKey(seed), SPLITS.index(split))


def session(split: str, seed: int = 0,
            params: FingertipParams = FingertipParams()) -> FingertipSession:  # fmt: skip
    """The simulated session that collected ``split``: each split is a session of its own, as
    the paper's two collections were."""
    return draw_session(params, jax.random.fold_in(_split_key(seed, split), 1))


def simulate(
    split: str,
    seed: int = 0,
    *,
    classes: ClassSpace = ClassSpace(),
    params: FingertipParams = FingertipParams(),
    stimulus: Circle = Circle(),
) -> xr.Dataset:
    """Collect a dataset on the simulated rig: the procedure of `collect` (the same plan, the
    same dataset), in one session of its own (`session`) and one batch.

    The rig believes the object lies at ``stimulus``; it lies where the session placed it, so
    the recorded displacements are off by the placement along each radius, as on a real rig.
    """
    collected_in = session(split, seed, params)
    targets = collection_plan(stimulus, classes)
    dx, dy = (float(v) for v in collected_in.placement_mm)
    placed = stimulus._replace(centre_x_mm=stimulus.centre_x_mm + dx,
                               centre_y_mm=stimulus.centre_y_mm + dy)  # fmt: skip
    xy = targets.reshape(-1, 2).astype(np.float32)
    poses = jax.vmap(placed.edge_pose)(xy[:, 0], xy[:, 1])
    grid = targets.shape[:2]
    taps = simulate_taps(params, _split_key(seed, split), poses.angle_deg.reshape(grid),
                         poses.offset_mm.reshape(grid), collected_in)  # fmt: skip
    attrs = {"split": split, "seed": seed, "stimulus": repr(stimulus),
             "platform": "simulated rig (palpate.io.datasets.simulate)",
             "sensor": repr(params),
             "session_rest_counts": np.asarray(collected_in.rest_counts),
             "session_taxel_gain": np.asarray(collected_in.taxel_gain),
             "session_placement_mm": np.asarray(collected_in.placement_mm)}  # fmt: skip
    return collection_dataset(np.asarray(taps), targets, classes, sample_rate_hz=params.rate_hz,
                              attrs=attrs)  # fmt: skip


def cache_dir() -> Path:
    """Where default datasets are cached: ``$PALPATE_CACHE_DIR`` or the user's cache directory."""
    return Path(os.environ.get("PALPATE_CACHE_DIR") or platformdirs.user_cache_dir("palpate"))


def compilation_cache_dir() -> str:
    """JAX's persistent compilation cache, which palpate's commands and a sweep's workers share,
    so an experiment's programs compile once a machine, not once a process:
    ``$JAX_COMPILATION_CACHE_DIR`` or ``jax/`` under `cache_dir`."""
    return os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(cache_dir() / "jax")


def cached_path(split: str, seed: int = 0, params: FingertipParams = FingertipParams()) -> Path:
    """Where `default` caches ``split``: a name carrying a fingerprint of all that shapes it."""
    _split_key(seed, split)  # validates the split before any work
    spec = repr((SIMULATOR_VERSION, params, Circle(), ClassSpace()))
    fingerprint = hashlib.sha256(spec.encode()).hexdigest()[:12]
    return cache_dir() / f"{split}-seed{seed}-{fingerprint}.nc"


def default(split: str, seed: int = 0, params: FingertipParams = FingertipParams()) -> xr.Dataset:
    """The built-in simulated dataset ``split`` ("train" or "test"), built once and cached; with
    ``params``, the same collection by a fingertip of those parameters (a sweep's cells).

    The cache file's name carries a fingerprint of everything that shapes the data, so a change
    of the simulator or its defaults rebuilds it instead of serving stale data.
    """
    path = cached_path(split, seed, params)
    if path.is_file():
        return load(path)
    ds = simulate(split, seed, params=params)
    save(ds, path)
    return ds


def describe(ds: xr.Dataset) -> str:
    """A short human-readable summary of a tap dataset."""
    taps = ds["taps"]
    lines = ["taps: " + ", ".join(f"{d}={n}" for d, n in taps.sizes.items()) + f" ({taps.dtype})"]
    lines += [f"{name}: {float(ds[name].min()):g}..{float(ds[name].max()):g}"
              for name in ("orientation_deg", "displacement_mm", "x_mm", "y_mm")
              if name in ds.variables and ds[name].size]  # fmt: skip
    if taps.size:
        rest = np.median(taps.isel(sample=slice(0, 5)).values)
        lines.append(f"counts: min {int(taps.min())}, max {int(taps.max())}, rest (median of "
                     f"first samples) {rest:g}")  # fmt: skip
    else:
        lines.append("counts: none (no taps)")
    lines += [f"{k}: {v}" for k, v in ds.attrs.items()]
    return "\n".join(lines)
