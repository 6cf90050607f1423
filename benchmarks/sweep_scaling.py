"""A sweep's scaling on this machine: the same sweep of 8 cells (4 seeds x 2 fingertip noise
levels, 20 runs x 4 thresholds x 20 decisions each) on a local cluster of 1 and of 2 workers,
beside the cells run one after another in this process once compiled.

- the speed-up of 2 workers over 1;
- the per-cell overhead: a worker's wall time per cell less the cell's own time in process
  (scheduling, transfer, writing, each worker's start and compilation spread over its cells);
- JAX's persistent compilation cache: the 2-worker sweep again with the cache empty.

    python benchmarks/sweep_scaling.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import jax

from palpate.sweeps import read_spec, run_cell, sweep

SPEC = """
[sweep]
runs = 20
decisions = 20
thresholds = [0.0, 0.5, 0.9, 0.99]
[axes]
seed = [0, 1, 2, 3]
noise_sd_counts = [0.37, 0.6]
"""


def timed_sweep(spec, workers: int, cache: str) -> float:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = cache  # the workers', inherited
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        sweep(spec, out, workers=workers, progress=False)
        return time.perf_counter() - start


def main() -> None:
    work = Path(tempfile.mkdtemp())
    (work / "spec.toml").write_text(SPEC)
    spec = read_spec(work / "spec.toml")
    cells = spec.cells()
    warm = str(work / "jax-warm")
    jax.config.update("jax_compilation_cache_dir", warm)
    run_cell(spec.fixed, cells[0])  # compiles (and fills the persistent cache)
    start = time.perf_counter()
    for cell in cells:
        run_cell(spec.fixed, cell)
    in_process = (time.perf_counter() - start) / len(cells)
    one, two = timed_sweep(spec, 1, warm), timed_sweep(spec, 2, warm)
    cold = timed_sweep(spec, 2, str(work / "jax-cold"))
    n = len(cells)
    print(f"{n} cells on {os.cpu_count()} cores; a cell in process, compiled: {in_process:.1f} s")
    print(f"{'sweep':<40}{'wall s':>9}{'per cell s':>12}{'overhead s':>12}")
    for label, wall, workers in (("1 worker, compilation cached", one, 1),
                                 ("2 workers, compilation cached", two, 2),
                                 ("2 workers, cache empty", cold, 2)):  # fmt: skip
        per_cell = wall * workers / n  # a worker's time per cell
        print(f"{label:<40}{wall:>9.1f}{per_cell:>12.1f}{per_cell - in_process:>12.1f}")
    print(f"speed-up of 2 workers over 1: {one / two:.2f}")


if __name__ == "__main__":
    main()
