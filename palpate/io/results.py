"""Experiment results on disk: one netCDF file (h5netcdf, compressed), written whole
(`save_results`) or streamed as an experiment runs (`stream_results`), and read lazily by one
loader, so what `palpate report` reads is checked to be what `run_experiment` wrote."""

from __future__ import annotations

from pathlib import Path

import h5netcdf
import numpy as np
import xarray as xr

from palpate.exploration.experiment import RESULT_DIMS, RESULT_VARIABLES
from palpate.io.datasets import read_netcdf
from palpate.io.files import write_atomic

__all__ = ["load_results", "save_results", "stream_results"]

COMPRESSION = {"compression": "gzip", "compression_opts": 4}


def save_results(results: xr.Dataset, path) -> Path:
    """Write ``results`` (from `palpate.exploration.run_experiment`) to ``path``, compressed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    compressed = {name: {"zlib": True, "complevel": 4} for name in results.data_vars}
    results.to_netcdf(path, engine="h5netcdf", encoding=compressed)
    return path


def stream_results(path):
    """A store for `run_experiment` (its ``store``) that writes each strategy's thresholds to the
    netCDF file ``path`` as they complete and returns the results read lazily from it
    (`load_results`): the paper's 10,000 runs hold gigabytes of results, which then never sit in
    memory whole. The file appears under its name only once complete (`write_atomic`)."""
    path = Path(path)

    def store(template: xr.Dataset, blocks) -> xr.Dataset:
        def write(tmp):
            template.to_netcdf(tmp, engine="h5netcdf")
            with h5netcdf.File(tmp, "a") as file:
                for s, h, variables in blocks:
                    for name, value in variables.items():
                        if name not in file.variables:
                            _create(file, name, value.dtype, template)
                        file.variables[name][s, h] = value

        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, write)
        return load_results(path)

    return store


def _create(file, name: str, dtype: np.dtype, template: xr.Dataset) -> None:
    """A results variable in ``file``, encoded as xarray encodes it (booleans as int8 marked
    ``dtype: bool``, floats with a NaN fill), chunked one strategy and threshold a chunk."""
    chunks = (1, 1, template.sizes["run"], template.sizes["decision"])
    boolean, floating = dtype == np.bool_, np.issubdtype(dtype, np.floating)
    variable = file.create_variable(
        name, RESULT_DIMS, np.int8 if boolean else dtype, chunks=chunks,
        fillvalue=np.nan if floating else None, **COMPRESSION,
    )  # fmt: skip
    if boolean:
        variable.attrs["dtype"] = "bool"


def load_results(path) -> xr.Dataset:
    """Read results written by `save_results` or `stream_results`, lazily (each variable is read
    when used, and not kept): FileNotFoundError if there is no file, ValueError unless it holds
    every variable of `run_experiment`'s results on their dims."""
    path = Path(path)
    results = read_netcdf(path, "no results file {path}", lazy=True)
    problems = [f"no {name}" if name not in results else f"{name} not on {RESULT_DIMS}"
                for name in RESULT_VARIABLES if name not in results
                or (name != "run_key" and results[name].dims != RESULT_DIMS)]  # fmt: skip
    problems += [f"{name} holds {results[name].dtype}, not numbers" for name in RESULT_VARIABLES
                 if name in results and results[name].dtype.kind not in "biuf"]  # fmt: skip
    problems += [f"no {dim}s" for dim in RESULT_DIMS if results.sizes.get(dim, 1) == 0]
    if problems:
        results.close()
        raise ValueError(f"{path} does not hold experiment results (palpate reproduce writes "
                         f"them): {'; '.join(problems)}")  # fmt: skip
    return results
