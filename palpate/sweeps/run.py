"""A sweep on dask.distributed: each cell is one task, written to ``DIR/cells/`` the moment it
is done (atomically), so a sweep killed at any point goes on where it stopped; the cells
combine into one dataset with a dimension per axis."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import dask
import jax
import numpy as np
import pandas as pd
import xarray as xr
from distributed import Client, LocalCluster, WorkerPlugin, as_completed
from tqdm.auto import tqdm

from palpate.adaptation import strategy_named
from palpate.cores import usable_cores
from palpate.exploration import DatasetEnvironment, SimulatedEnvironment, run_experiment
from palpate.io import datasets
from palpate.io.datasets import read_netcdf
from palpate.io.files import write_atomic
from palpate.io.results import save_results
from palpate.models import likelihood_named
from palpate.sweeps.spec import Spec, cell_name
from palpate.world import FingertipParams, object_named

__all__ = ["ShareCores", "combine", "load_sweep", "run_cell", "sweep"]

_PRE_SPAWN = "distributed.nanny.pre-spawn-environ"  # dask settings of a worker before it starts


def run_cell(fixed: dict, cell: dict) -> xr.Dataset:
    """One cell: `run_experiment` with the settings ``fixed | cell``, as `palpate reproduce`
    runs it (the likelihood fitted on the train collection, the test collection as the world),
    both collections simulated with the cell's fingertip parameters (and cached, so the cells
    of one fingertip simulate them once); one coordinate per axis."""
    settings = {**fixed, **cell}
    overrides = {k: v for k, v in settings.items() if k in FingertipParams._fields}
    fingertip = FingertipParams()._replace(**overrides)
    train, test = (datasets.default(split, params=fingertip) for split in datasets.SPLITS)
    world = (SimulatedEnvironment(fingertip, session=datasets.session("test", params=fingertip))
             if settings["environment"] == "simulated" else DatasetEnvironment(test))  # fmt: skip
    likelihood = likelihood_named(settings["likelihood"])
    strategy = strategy_named(settings["strategy"], settings["forward"], settings["confidence"])
    results = run_experiment(
        likelihood, likelihood.fit(train), world, strategies=[strategy],
        thresholds=settings["thresholds"], n_runs=settings["runs"],
        n_decisions=settings["decisions"], key=jax.random.PRNGKey(settings["seed"]),
        contour=object_named(settings["object"]), max_taps=settings["max_taps"],
        reposition=settings["reposition"], progress=False,
    ).isel(strategy=0, drop=True)  # fmt: skip
    results.attrs = {"cell": json.dumps(cell), "settings": json.dumps(settings)}
    return results.expand_dims({name: [value] for name, value in cell.items()})


def sweep(spec: Spec, out, *, client=None, workers: int | None = None,
          progress: bool = True) -> xr.Dataset:  # fmt: skip
    """Run every cell of ``spec`` not yet in ``out/cells/`` on ``client`` (a
    `distributed.Client`; None: a `LocalCluster` of ``workers`` processes, one thread each,
    each on its share of the cores), then combine them all into ``out/sweep.nc``; returns that
    dataset.

    ``out/spec.json`` records the sweep; ``out`` holding another is refused (ValueError)."""
    out = Path(out)
    cells_dir, recorded = out / "cells", out / "spec.json"
    if recorded.is_file() and recorded.read_text() != spec.canonical():
        raise ValueError(f"{out} holds another sweep (spec.json differs); choose another --out")
    cells_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(recorded, lambda tmp: tmp.write_text(spec.canonical()))
    every = spec.cells()
    todo = [cell for cell in every if not (cells_dir / f"{cell_name(cell)}.nc").is_file()]
    if todo:
        own = client is None
        if own:  # its workers share JAX's persistent cache: a program compiles once a sweep
            cache = datasets.compilation_cache_dir()
            workers = workers or min(len(todo), usable_cores())
            # dask's nanny starts workers with glibc's MALLOC_TRIM_THRESHOLD_ at 64 KiB: XLA's
            # buffers, freed and mapped afresh at every step, about doubled a cell's time
            with dask.config.set({f"{_PRE_SPAWN}.MALLOC_TRIM_THRESHOLD_": None}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       env={"JAX_COMPILATION_CACHE_DIR": cache})  # fmt: skip
            client = Client(cluster)
            client.register_plugin(ShareCores(workers))
        try:
            futures = {client.submit(run_cell, spec.fixed, cell, key=f"cell-{cell_name(cell)}",
                                     pure=False): cell for cell in todo}  # fmt: skip
            with tqdm(total=len(every), initial=len(every) - len(todo), unit="cell",
                      desc="sweep", disable=not progress) as bar:  # fmt: skip
                for future in as_completed(futures):
                    path = cells_dir / f"{cell_name(futures[future])}.nc"
                    write_atomic(path, lambda tmp, f=future: save_results(f.result(), tmp))
                    bar.update()
        finally:
            if own:
                client.close()
                cluster.close()
    combined = combine(spec, out)
    write_atomic(out / "sweep.nc", lambda tmp: save_results(combined, tmp))
    return combined


def combine(spec: Spec, out) -> xr.Dataset:
    """The cells in ``out/cells/`` as one dataset: dims ``(*axes, threshold, run, decision)``
    in SPEC's order; ``attrs["spec"]`` the sweep."""
    cells = {cell_name(c): c for c in spec.cells()}

    def nest(axes: list, chosen: dict) -> xr.Dataset:
        if not axes:
            return xr.load_dataset(Path(out) / "cells" / f"{cell_name(chosen)}.nc",
                                   engine="h5netcdf")  # fmt: skip
        name, rest = axes[0], axes[1:]
        # the axis's values from SPEC: concatenated coordinates would keep the first's width
        values = pd.Index(np.array(spec.axes[name]), name=name)
        return xr.concat([nest(rest, {**chosen, name: v}).drop_vars(name)
                          for v in spec.axes[name]], dim=values, combine_attrs="drop")  # fmt: skip

    missing = [n for n in cells if not (Path(out) / "cells" / f"{n}.nc").is_file()]
    if missing:
        raise ValueError(f"{out} lacks {len(missing)} cells, the first {missing[0]}")
    combined = nest(list(spec.axes), {})
    combined.attrs = {"spec": spec.canonical()}
    return combined


class ShareCores(WorkerPlugin):
    """Worker ``i`` of ``n`` (a `LocalCluster` names them 0 to n - 1, a restarted one keeps its
    name) runs on the i-th of n equal shares of the cores, set for every thread before its first
    cell: a cell spreads over all the cores it may use (`usable_cores`), and n workers each
    spreading over every core contend for them (measured: benchmarks/sweep_scaling.py)."""

    idempotent = True

    def __init__(self, n_workers: int):
        self.n_workers = n_workers

    def setup(self, worker) -> None:
        tasks = Path("/proc/self/task")  # the threads, each with an affinity of its own
        if not (hasattr(os, "sched_setaffinity") and tasks.is_dir()):
            return  # no affinity to set (macOS, Windows): the workers share the cores
        cores, i = sorted(os.sched_getaffinity(0)), int(worker.name) % self.n_workers
        start, stop = i * len(cores) // self.n_workers, (i + 1) * len(cores) // self.n_workers
        for thread in tasks.iterdir():  # more workers than cores: one core each, shared
            with contextlib.suppress(ProcessLookupError):  # a thread that has ended since
                os.sched_setaffinity(int(thread.name), cores[start : max(stop, start + 1)])


def load_sweep(path) -> xr.Dataset:
    """A sweep's combined dataset (``DIR/sweep.nc``), refused (ValueError) unless it is one."""
    combined = read_netcdf(path, "no sweep at {path} (palpate sweep writes DIR/sweep.nc)")
    tail = ("threshold", "run", "decision")
    if ("spec" not in combined.attrs or "angle_error_deg" not in combined
            or combined["angle_error_deg"].dims[-3:] != tail):  # fmt: skip
        raise ValueError(f"{path} is not a sweep's dataset (palpate sweep writes them)")
    return combined
