"""A sweep's scaling on this machine: the same sweep of 8 cells (4 seeds x 2 fingertip noise
levels, 20 runs x 4 thresholds x 20 decisions each) on a local cluster of 1 and of 2 workers
(each worker on its share of the cores), beside one cell run in a process of its own once
compiled, on all the cores and on one worker's share.

- the speed-up of 2 workers over 1;
- the per-cell overhead: a worker's wall time per cell less the cell's own time in a process on
  as many cores (scheduling, transfer, writing, each worker's start and compilation spread over
  its cells);
- JAX's persistent compilation cache: the 2-worker sweep again with the cache empty.

    python benchmarks/sweep_scaling.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPEC = """
[sweep]
runs = 20
decisions = 20
thresholds = [0.0, 0.5, 0.9, 0.99]
[axes]
seed = [0, 1, 2, 3]
noise_sd_counts = [0.37, 0.6]
"""


def cell_seconds(spec_path: Path, cores: list[int], cache: str) -> float:
    """A compiled cell's wall time (the mean over the sweep's cells) in a process of its own on
    ``cores``, filling the persistent compilation cache ``cache``."""
    script = (f"import os; os.sched_setaffinity(0, {cores}); import sys; "
              f"sys.path.insert(0, {str(Path(__file__).parent)!r}); import sweep_scaling as b; "
              f"b.print_cell_seconds({str(spec_path)!r})")  # fmt: skip
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": cache}
    out = subprocess.run([sys.executable, "-c", script], check=True, capture_output=True,
                         text=True, env=env)  # fmt: skip
    return float(out.stdout.split()[-1])


def print_cell_seconds(spec_path: str) -> None:
    from palpate.sweeps import read_spec, run_cell

    spec = read_spec(spec_path)
    cells = spec.cells()
    run_cell(spec.fixed, cells[0])  # compiles
    start = time.perf_counter()
    for cell in cells:
        run_cell(spec.fixed, cell)
    print((time.perf_counter() - start) / len(cells))


def timed_sweep(spec, workers: int, cache: str) -> float:
    from palpate.sweeps import sweep

    os.environ["JAX_COMPILATION_CACHE_DIR"] = cache  # the workers', inherited
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        sweep(spec, out, workers=workers, progress=False)
        return time.perf_counter() - start


def main() -> None:
    from palpate.sweeps import read_spec

    work = Path(tempfile.mkdtemp())
    (work / "spec.toml").write_text(SPEC)
    spec, cores = read_spec(work / "spec.toml"), sorted(os.sched_getaffinity(0))
    warm = str(work / "jax-warm")
    alone = {w: cell_seconds(work / "spec.toml", cores[: len(cores) // w], warm) for w in (1, 2)}
    one, two = timed_sweep(spec, 1, warm), timed_sweep(spec, 2, warm)
    cold = timed_sweep(spec, 2, str(work / "jax-cold"))
    n = len(spec.cells())
    half = len(cores) // 2
    print(f"{n} cells on {len(cores)} cores; a compiled cell in a process of its own: "
          f"{alone[1]:.1f} s on {len(cores)} cores, {alone[2]:.1f} s on {half}")  # fmt: skip
    print(f"{'sweep':<32}{'wall s':>9}{'a worker s/cell':>17}{'overhead s/cell':>17}")
    for label, wall, workers in (("1 worker, compilation cached", one, 1),
                                 ("2 workers, compilation cached", two, 2),
                                 ("2 workers, cache empty", cold, 2)):  # fmt: skip
        per_cell = wall * workers / n
        print(f"{label:<32}{wall:>9.1f}{per_cell:>17.1f}{per_cell - alone[workers]:>17.1f}")
    print(f"speed-up of 2 workers over 1: {one / two:.2f}")


if __name__ == "__main__":
    main()
