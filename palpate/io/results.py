"""Experiment results on disk: one netCDF file (h5netcdf, compressed), saved and loaded by one
pair, so what `palpate report` reads is checked to be what `run_experiment` wrote."""

from __future__ import annotations

from pathlib import Path

import xarray as xr

from palpate.exploration.experiment import RESULT_DIMS, RESULT_VARIABLES
from palpate.io.datasets import read_netcdf

__all__ = ["load_results", "save_results"]


def save_results(results: xr.Dataset, path) -> Path:
    """Write ``results`` (from `palpate.exploration.run_experiment`) to ``path``, compressed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    compressed = {name: {"zlib": True, "complevel": 4} for name in results.data_vars}
    results.to_netcdf(path, engine="h5netcdf", encoding=compressed)
    return path


def load_results(path) -> xr.Dataset:
    """Read results written by `save_results`: FileNotFoundError if there is no file,
    ValueError unless it holds every variable of `run_experiment`'s results on their dims."""
    path = Path(path)
    results = read_netcdf(path, "no results file {path}")
    problems = [f"no {name}" if name not in results else f"{name} not on {RESULT_DIMS}"
                for name in RESULT_VARIABLES if name not in results
                or (name != "run_key" and results[name].dims != RESULT_DIMS)]  # fmt: skip
    problems += [f"{name} holds {results[name].dtype}, not numbers" for name in RESULT_VARIABLES
                 if name in results and results[name].dtype.kind not in "biuf"]  # fmt: skip
    problems += [f"no {dim}s" for dim in RESULT_DIMS if results.sizes.get(dim, 1) == 0]
    if problems:
        raise ValueError(f"{path} does not hold experiment results (palpate reproduce writes "
                         f"them): {'; '.join(problems)}")  # fmt: skip
    return results
