"""Monte Carlo experiments: many runs of contour following, over thresholds and strategies."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import jax
import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from palpate.adaptation.strategies import strategy_named
from palpate.exploration.contour import START_SPREAD_MM, follow_contour, following_defaults
from palpate.inference.evidence import check_thresholds
from palpate.models.classes import ClassSpace
from palpate.world.objects import Circle

__all__ = ["PAPER_THRESHOLDS", "RESULT_DIMS", "RESULT_VARIABLES", "run_experiment"]

PAPER_THRESHOLDS = tuple(np.round(np.r_[np.arange(0.0, 0.951, 0.05), 0.99], 2))

RESULT_DIMS = ("strategy", "threshold", "run", "decision")
"""The dims of every variable of `run_experiment`'s results but ``run_key``."""
RESULT_VARIABLES = (
    "angle_error_deg", "position_error_mm", "taps", "decided", "lost", "angle_deg",
    "true_angle_deg", "position_mm", "true_position_mm", "true_offset_mm", "x_mm", "y_mm",
    "delta", "alpha", "prediction_correct", "run_key",
)  # fmt: skip


def run_experiment(
    likelihood,
    params,
    environment,
    *,
    strategies=("active",),
    thresholds=PAPER_THRESHOLDS,
    n_runs: int = 100,
    n_decisions: int = 72,
    key=None,
    contour=Circle(),
    max_taps: int = 50,
    step_mm: float | None = None,
    u_fix: int | None = None,
    start_spread_mm: float = START_SPREAD_MM,
    runs_per_batch: int = 100,
    progress: bool = True,
) -> xr.Dataset:
    """Contour following with every strategy at every threshold, ``n_runs`` runs each.

    Runs are vmapped in batches of ``runs_per_batch``, decisions scanned, taps in a while loop;
    each strategy is compiled once and called per threshold, so a batch's decisions wait only
    for the slowest run at the same threshold (vmapping thresholds too would make every lane wait
    for the highest's taps); the calls run in one thread per core. Run ``i`` always uses the
    ``i``-th key of ``split(key, n_runs)``, so neither the batching nor the threads change the
    numbers.

    Args:
        likelihood, params: the likelihood and its fitted parameters.
        environment: a `palpate.exploration.Environment`.
        strategies: names or `Strategy` objects.
        thresholds: belief thresholds in [0, 1].
        key: PRNG key (default ``PRNGKey(0)``).
        contour: the object followed.
        max_taps: the cap on taps in a decision.
        step_mm: the step along the tangent after a decision (default: the contour's perimeter
            over the number of angle classes, one angle class of a circle).
        u_fix: the position class active perception seeks (default: the one holding the edge).
        start_spread_mm: each run starts within this distance of the edge, along its normal.

    Returns:
        dims ``(strategy, threshold, run, decision)``: ``angle_error_deg``,
        ``position_error_mm``, ``taps``, ``decided``, ``lost`` (the sensor off the explored
        band at the decision's last tap: `ClassSpace.off_band`), the perceived and true angles and
        positions, the path ``x_mm``, ``y_mm``, and the adaptation: ``delta`` (angle classes),
        ``alpha`` and ``prediction_correct`` (NaN where a strategy made no prediction); and
        ``run_key`` ``(run, key_word)``, each run's PRNG key, shared by every strategy and
        threshold: the runs are paired (`palpate.analysis.statistics.paired_comparison`).
    """
    classes: ClassSpace = environment.classes
    thresholds = check_thresholds(thresholds, ndim=1)
    if n_runs < 1 or n_decisions < 1 or max_taps < 1:
        raise ValueError(
            f"n_runs, n_decisions and max_taps must be >= 1, got {n_runs}, {n_decisions}, "
            f"{max_taps}"
        )
    strategies = [strategy_named(s) if isinstance(s, str) else s for s in strategies]
    likelihood.check_classes(params, classes)
    key = jax.random.PRNGKey(0) if key is None else key
    step_mm, u_fix = following_defaults(contour, classes, step_mm, u_fix)
    observe = environment.observer(likelihood, params)
    keys = jax.random.split(key, n_runs)

    records = []
    # one jitted call per (threshold, batch), run by as many threads as cores: XLA keeps a
    # small batch on one core, and a call releases the GIL, so the cores share the calls
    workers = max(1, min(len(thresholds), os.cpu_count() or 1))
    with tqdm(total=len(strategies) * len(thresholds) * n_runs, desc="runs", unit="run",
              disable=not progress) as bar, ThreadPoolExecutor(workers) as pool:  # fmt: skip
        for strategy in strategies:
            run = partial(follow_contour, observe=observe, strategy=strategy, contour=contour,
                          classes=classes, n_decisions=n_decisions, max_taps=max_taps,
                          step_mm=step_mm, u_fix=u_fix,
                          start_spread_mm=start_spread_mm)  # fmt: skip
            batched = jax.jit(jax.vmap(run, in_axes=(0, None)))

            def call(threshold, chunk, batched=batched):
                out = jax.tree.map(np.asarray, batched(chunk, np.float32(threshold)))
                bar.update(len(chunk))
                return out

            batches = range(0, n_runs, runs_per_batch)
            calls = [[pool.submit(call, threshold, keys[lo : lo + runs_per_batch])
                      for lo in batches] for threshold in thresholds]  # fmt: skip
            per_threshold = [jax.tree.map(lambda *xs: np.concatenate(xs),
                                          *(c.result() for c in row)) for row in calls]  # fmt: skip
            records.append(jax.tree.map(lambda *xs: np.stack(xs), *per_threshold))
    record = jax.tree.map(lambda *xs: np.stack(xs), *records)  # [strategy, threshold, run, dec]
    return _to_dataset(record, keys, strategies, thresholds, classes, likelihood, contour,
                       environment)  # fmt: skip


def _key_words(keys) -> np.ndarray:
    """The raw words of PRNG keys ``[n]`` (typed or legacy uint32), ``[n, words]``."""
    if jax.dtypes.issubdtype(keys.dtype, jax.dtypes.prng_key):
        keys = jax.random.key_data(keys)
    return np.asarray(keys, np.uint32)


def _to_dataset(r, keys, strategies, thresholds, classes, likelihood, contour, environment):
    angle_error, position_error = classes.class_errors(
        r.angle_class, r.position_class, r.true_angle_class, r.true_position_class
    )
    positions = np.asarray(classes.positions_mm)
    variables = {
        "angle_error_deg": angle_error,
        "position_error_mm": position_error,
        "taps": r.taps,
        "decided": r.decided,
        "lost": classes.off_band(r.true_offset_mm),
        "angle_deg": r.angle_class * classes.angle_step_deg,
        "true_angle_deg": r.true_angle_deg,
        "position_mm": positions[r.position_class],
        "true_position_mm": positions[r.true_position_class],
        "true_offset_mm": r.true_offset_mm,
        "x_mm": r.x_mm,
        "y_mm": r.y_mm,
        "delta": r.delta,
        "alpha": r.alpha,
        "prediction_correct": r.prediction_correct,
    }
    data = {name: (RESULT_DIMS, np.asarray(value)) for name, value in variables.items()}
    data["run_key"] = (("run", "key_word"), _key_words(keys))
    return xr.Dataset(
        data,
        coords={
            "strategy": [s.name for s in strategies],
            "threshold": thresholds,
            "run": np.arange(r.taps.shape[2]),
            "decision": np.arange(r.taps.shape[3]),
        },
        attrs={
            "likelihood": repr(likelihood),
            "contour": repr(contour),
            "environment": type(environment).__name__,
            "pairing": "run i uses the key run_key[i] for every strategy and threshold (its "
            "start and its taps' noise), so errors are paired by run",
        },
    )
