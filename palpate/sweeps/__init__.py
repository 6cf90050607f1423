"""Sweeps beyond one run: SPEC.toml's axes crossed into cells, each one task on
dask.distributed, resumable, combined into one dataset (``palpate sweep``)."""

from palpate.sweeps.report import write_sweep_report
from palpate.sweeps.run import combine, load_sweep, run_cell, sweep
from palpate.sweeps.spec import AXES, DEFAULTS, Spec, cell_name, read_spec

__all__ = [
    "AXES",
    "DEFAULTS",
    "Spec",
    "cell_name",
    "combine",
    "load_sweep",
    "read_spec",
    "run_cell",
    "sweep",
    "write_sweep_report",
]
