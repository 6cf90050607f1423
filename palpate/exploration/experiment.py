"""Monte Carlo experiments: many runs of contour following, over thresholds and strategies."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import partial
from typing import NamedTuple

import jax
import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from palpate.adaptation.strategies import strategy_named
from palpate.cores import LOOP_PROGRAMS, usable_cores
from palpate.exploration.contour import START_SPREAD_MM, contour_runs, following_defaults
from palpate.exploration.lanes import check_reposition
from palpate.inference.evidence import check_thresholds
from palpate.models.classes import ClassSpace
from palpate.world.objects import Circle

__all__ = [
    "ACCELERATOR_LANES",
    "PAPER_THRESHOLDS",
    "RESULT_DIMS",
    "RESULT_VARIABLES",
    "CallPlan",
    "call_plan",
    "in_memory",
    "run_experiment",
]

PAPER_THRESHOLDS = tuple(np.round(np.r_[np.arange(0.0, 0.951, 0.05), 0.99], 2))

RESULT_DIMS = ("strategy", "threshold", "run", "decision")
"""The dims of every variable of `run_experiment`'s results but ``run_key``."""
RESULT_VARIABLES = (
    "angle_error_deg", "position_error_mm", "taps", "decided", "lost", "angle_deg",
    "true_angle_deg", "position_mm", "true_position_mm", "true_offset_mm", "x_mm", "y_mm",
    "delta", "alpha", "prediction_correct", "run_key",
)  # fmt: skip


class CallPlan(NamedTuple):
    """How `run_experiment` deals a strategy's jobs out (`call_plan`).

    Attributes:
        n_lanes: lanes a call (`palpate.exploration.lanes`).
        runs_per_call: jobs a call at most.
        workers: calls at once, a thread each.
    """

    n_lanes: int
    runs_per_call: int
    workers: int


ACCELERATOR_LANES = 8192
"""Lanes a call on a device other than the CPU (a GPU): a tap's arrays are then [8192, 1296]
floats, enough to occupy a card's cores where the CPU's 64 would leave them idle at every tap.
A starting point, not a measurement: no GPU was lent to this work (benchmarks/README.md says
how to find the best on a card)."""


def call_plan(backend: str, n_lanes: int | None = None,
              runs_per_call: int | None = None) -> CallPlan:  # fmt: skip
    """`run_experiment`'s plan on JAX's ``backend`` (`jax.default_backend()`), ``n_lanes`` and
    ``runs_per_call`` kept where given: on a CPU 64 lanes (a call's beliefs stay in a core's
    cache, docs/performance.md) and 2,000 jobs a call, a call a usable core at once; elsewhere
    `ACCELERATOR_LANES` lanes and eight times as many jobs a call, one call at a time (a call
    has the whole device)."""
    if backend == "cpu":
        lanes = 64 if n_lanes is None else n_lanes
        return CallPlan(lanes, 2000 if runs_per_call is None else runs_per_call, usable_cores())
    lanes = ACCELERATOR_LANES if n_lanes is None else n_lanes
    return CallPlan(lanes, 8 * lanes if runs_per_call is None else runs_per_call, 1)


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
    reposition: str = "edge",
    n_lanes: int | None = None,
    runs_per_call: int | None = None,
    store=None,
    attrs: dict | None = None,
    progress: bool = True,
) -> xr.Dataset:
    """Contour following with every strategy at every threshold, ``n_runs`` runs each.

    Each (threshold, run) is a job; a strategy's jobs are dealt out to calls of at most
    ``runs_per_call`` jobs (at least one per core on a CPU, run by one thread per core), each
    running its jobs on ``n_lanes`` lanes, or as many as it has jobs where they are fewer
    (`palpate.exploration.lanes`: a lane whose decision is over takes the next, so no lane waits
    for the slowest); their defaults are the device's (`call_plan`). Each strategy is compiled
    once. Run ``i`` always uses the ``i``-th key of ``split(key, n_runs)``, so neither the lanes,
    the calls nor the threads change a draw (`palpate.exploration.lanes`).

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
        reposition: the normal Eq. 10 moves the sensor along between taps
            (`palpate.exploration.lanes.REPOSITION`): the edge's (the paper's offline circle) or
            the perceived angle's (a rig's).
        n_lanes, runs_per_call: lanes a call and jobs a call at most (default: `call_plan`'s
            for JAX's default device).
        store: where the results go as each strategy's thresholds complete, ``store(template,
            blocks)`` (see `in_memory`, the default); `palpate.io.results.stream_results` writes
            them to a file instead, so that 10,000 runs (gigabytes) never sit in memory whole.
        attrs: more attributes of the results (the settings of the command that ran them).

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
    plan = call_plan(jax.default_backend(), n_lanes, runs_per_call)
    counts = {"n_runs": n_runs, "n_decisions": n_decisions, "max_taps": max_taps,
              "n_lanes": plan.n_lanes, "runs_per_call": plan.runs_per_call}  # fmt: skip
    if min(counts.values()) < 1:
        raise ValueError(f"{', '.join(counts)} must be >= 1, got {list(counts.values())}")
    strategies = [strategy_named(s) if isinstance(s, str) else s for s in strategies]
    likelihood.check_params(params, classes)
    check_reposition(reposition)
    key = jax.random.PRNGKey(0) if key is None else key
    step_mm, u_fix = following_defaults(contour, classes, step_mm, u_fix)
    observe = environment.observer(likelihood, params)
    keys = jax.random.split(key, n_runs)

    # every (threshold, run) of a strategy is one job; the calls deal them out round robin, so
    # each holds every threshold, highest first: its last runs are its shortest
    jobs = np.array([(h, i) for h in np.argsort(-thresholds, kind="stable")
                     for i in range(n_runs)])  # fmt: skip
    n_calls = max(min(plan.workers, len(jobs)), -(-len(jobs) // plan.runs_per_call))
    per_call = -(-len(jobs) // n_calls)
    n_lanes = min(plan.n_lanes, per_call)  # a lane without a job would only idle
    template = _template(keys, strategies, thresholds, n_decisions, likelihood, contour,
                         environment, {"reposition": reposition, **(attrs or {})})  # fmt: skip

    def strategy_records(strategy, pool, bar):
        """A strategy's decision records, fields ``[threshold, run, decision]``: one jitted call
        per share of the jobs, run by the plan's threads (on a CPU as many as cores: XLA keeps a
        call's lanes on one core, and a call releases the GIL, so the cores share the calls)."""
        runs = _compiled_runs(
            keys[:1].repeat(per_call, 0), np.zeros(per_call, np.float32), observe=observe,
            n_runs=np.int32(per_call), strategy=strategy, contour=contour, classes=classes,
            n_decisions=n_decisions, max_taps=max_taps, step_mm=step_mm, u_fix=u_fix,
            start_spread_mm=start_spread_mm, n_lanes=n_lanes, reposition=reposition,
        )  # fmt: skip

        def call(share):
            padded = np.resize(share, (per_call, 2))  # one shape for every call
            out = runs(keys[padded[:, 1]], thresholds[padded[:, 0]].astype(np.float32),
                       observe=observe, n_runs=np.int32(len(share)))  # fmt: skip
            bar.update(len(share))
            return share, jax.tree.map(lambda x: np.asarray(x)[: len(share)], out)

        records, shape = None, (len(thresholds), n_runs, n_decisions)
        for share, out in pool.map(call, [jobs[c::n_calls] for c in range(n_calls)]):
            if records is None:
                records = jax.tree.map(lambda x: np.zeros(shape, x.dtype), out)
            for field, value in zip(records, out, strict=True):
                field[share[:, 0], share[:, 1]] = value
        return records

    def blocks():
        """``(strategy, threshold, variables [run, decision])`` as each strategy's runs end: one
        strategy's decisions in memory at a time."""
        bar = tqdm(total=len(strategies) * len(jobs), desc="runs", unit="run",
                   disable=not progress)  # fmt: skip
        with bar, ThreadPoolExecutor(plan.workers) as pool:
            for s, strategy in enumerate(strategies):
                records = strategy_records(strategy, pool, bar)
                for h in range(len(thresholds)):
                    yield s, h, _variables(jax.tree.map(lambda x, h=h: x[h], records), classes)

    return (in_memory if store is None else store)(template, blocks())


def in_memory(template: xr.Dataset, blocks) -> xr.Dataset:
    """`run_experiment`'s default store: the results as arrays in memory.

    Args:
        template: the results' coordinates, ``run_key`` and attributes, no variables yet.
        blocks: ``(strategy index, threshold index, {name: [run, decision] array})``, every
            strategy and threshold once.
    """
    shape = tuple(template.sizes[dim] for dim in RESULT_DIMS)
    data = {}
    for s, h, variables in blocks:
        for name, value in variables.items():
            if name not in data:
                data[name] = np.zeros(shape, value.dtype)
            data[name][s, h] = value
    variables = {name: (RESULT_DIMS, value) for name, value in data.items()}
    return xr.Dataset(variables | {"run_key": template.run_key}, template.coords, template.attrs)


# the settings of `contour_runs` its program is compiled for; the observer is an argument: its
# arrays (a dataset's table of log-likelihoods) as constants XLA would fold, compiled anew for
# every likelihood's parameters
_STATIC = ("strategy", "contour", "classes", "n_decisions", "max_taps", "step_mm", "u_fix",
           "start_spread_mm", "n_lanes", "reposition")  # fmt: skip
_contour_runs = jax.jit(contour_runs, static_argnames=_STATIC, compiler_options=LOOP_PROGRAMS)


def _compiled_runs(*args, observe, n_runs, **static):
    """`contour_runs` compiled for these arguments' shapes and these settings, here, once:
    threads calling a jitted function first would each compile it. Compiled once a process for
    hashable settings (a sweep's cells, a reproduction's strategies), afresh for a strategy that
    holds arrays (a prior read from a file)."""
    try:
        hash(tuple(static.values()))
        lower = partial(_contour_runs.lower, **static)
    except TypeError:
        lower = jax.jit(partial(contour_runs, **static), compiler_options=LOOP_PROGRAMS).lower
    return lower(*args, observe=observe, n_runs=n_runs).compile()


def _key_words(keys) -> np.ndarray:
    """The raw words of PRNG keys ``[n]`` (typed or legacy uint32), ``[n, words]``."""
    if jax.dtypes.issubdtype(keys.dtype, jax.dtypes.prng_key):
        keys = jax.random.key_data(keys)
    return np.asarray(keys, np.uint32)


def _variables(r, classes: ClassSpace) -> dict[str, np.ndarray]:
    """The results' variables (`RESULT_VARIABLES` but ``run_key``) of decision records ``r``,
    copies: a view would keep a strategy's whole buffer of records alive while a store holds
    the last threshold's variables and the next strategy runs."""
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
    return {name: np.array(value) for name, value in variables.items()}


def _template(keys, strategies, thresholds, n_decisions, likelihood, contour, environment, attrs):
    """The results without their variables: coordinates, ``run_key`` and attributes."""
    return xr.Dataset(
        {"run_key": (("run", "key_word"), _key_words(keys))},
        coords={
            "strategy": [s.name for s in strategies],
            "threshold": thresholds,
            "run": np.arange(len(keys)),
            "decision": np.arange(n_decisions),
        },
        attrs={
            "likelihood": repr(likelihood),
            "contour": repr(contour),
            "environment": type(environment).__name__,
            "pairing": "run i uses the key run_key[i] for every strategy and threshold (its "
            "start and its taps' noise), so errors are paired by run",
            **(attrs or {}),
        },
    )
