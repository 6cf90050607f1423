"""The main job, `palpate reproduce`, as a function: the paper's contour-following experiments on
the built-in simulated datasets, their results file and their report."""

from __future__ import annotations

import time
from pathlib import Path

import jax
import numpy as np

from palpate.adaptation import STRATEGIES, strategy_named
from palpate.analysis.likelihoods import compare_likelihoods, write_comparison
from palpate.analysis.report import BAYES_RUNS, check_bayes_runs, write_report
from palpate.exploration import (
    PAPER_THRESHOLDS,
    DatasetEnvironment,
    SimulatedEnvironment,
    run_experiment,
)
from palpate.exploration.lanes import check_reposition
from palpate.inference import check_thresholds
from palpate.io import datasets
from palpate.io.results import stream_results
from palpate.models import ClassPrior, likelihood_named
from palpate.models.params import load_prior
from palpate.world import object_named

__all__ = ["COMPARED_LIKELIHOODS", "ENVIRONMENTS", "reproduce"]

COMPARED_LIKELIHOODS = ("histogram", "gaussian", "gaussian-full")
ENVIRONMENTS = ("dataset", "simulated")


def reproduce(out, *, likelihood: str = "histogram", strategies=tuple(STRATEGIES),
              forward: str = "paper", confidence: str = "paper", prior=None,
              thresholds=PAPER_THRESHOLDS,
              runs: int = 100, decisions: int = 72, object: str = "circle",
              environment: str = "dataset", reposition: str = "edge",
              compare=COMPARED_LIKELIHOODS, seed: int = 0,
              bayes_runs: int = BAYES_RUNS, command: str | None = None,
              progress: bool = True):  # fmt: skip
    """Fit ``likelihood`` to the built-in training set, follow ``object`` with each strategy at
    each threshold (`palpate.exploration.run_experiment`), save ``out/results.nc``, compare the
    likelihoods ``compare`` (none: skipped) and write the report (`write_report`) to ``out``.

    Args:
        prior: the class prior every decision starts from: a `ClassPrior`, a file of one
            (`palpate.models.params.load_prior`), or None (flat, as in the paper).
        environment: ``dataset``, the test collection's recorded taps (the paper's offline mode),
            or ``simulated``, fresh taps from the test collection's session.
        reposition: the normal Eq. 10 moves the sensor along (`palpate.exploration.REPOSITION`).
        bayes_runs: runs the report's Bayesian comparison reads (0: none).
        command: the command line, for the report's manifest.

    Every argument is checked before any work. Returns ``(results, path of index.md)``.
    """
    fitted, contour = likelihood_named(likelihood), object_named(object)
    described = "flat" if prior is None else str(prior)
    if prior is not None and not isinstance(prior, ClassPrior):
        prior = load_prior(prior)
    elif prior is not None:
        described = "given as a ClassPrior"
    if not strategies or len(set(strategies)) != len(strategies):
        raise ValueError(
            f"strategies must be named once each, at least one, got {list(strategies)}"
        )
    strategies = [strategy_named(name, forward, confidence, prior) for name in strategies]
    compared = [likelihood_named(name) for name in dict.fromkeys(compare)]
    thresholds = check_thresholds(thresholds, ndim=1)
    if len(np.unique(thresholds)) != len(thresholds):
        raise ValueError(f"thresholds must differ, got {thresholds.tolist()}")
    if environment not in ENVIRONMENTS:
        raise ValueError(f"unknown environment {environment!r}; choose one of {ENVIRONMENTS}")
    check_reposition(reposition)
    if not 0 <= seed < 2**32:
        raise ValueError(f"seed must be in [0, 2**32), got {seed}")
    check_bayes_runs(bayes_runs)
    out, timings, start = Path(out), {}, time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)  # an unwritable --out fails now, not after the work

    def lap(stage):
        timings[stage] = round(time.perf_counter() - start - sum(timings.values()), 1)

    train, test = datasets.default("train"), datasets.default("test")
    # fresh taps come from the test collection's session: another mounting than training's
    world = (SimulatedEnvironment(session=datasets.session("test"))
             if environment == "simulated" else DatasetEnvironment(test))  # fmt: skip
    params = fitted.fit(train)
    lap("datasets_and_fit")
    # streamed to the results file: the paper's 10,000 runs do not sit in memory whole
    results = run_experiment(
        fitted, params, world, strategies=strategies, thresholds=thresholds, n_runs=runs,
        n_decisions=decisions, key=jax.random.PRNGKey(seed), contour=contour,
        reposition=reposition, store=stream_results(out / "results.nc"), progress=progress,
        attrs=dict(seed=seed, object=object, forward=forward, confidence=confidence,
                   prior=described),
    )  # fmt: skip
    lap("experiment")
    table = None
    if compared:
        table = compare_likelihoods(train, test, compared, progress=progress)
        write_comparison(table, out)
        lap("likelihoods")
    index = write_report(results, out, contour=contour, likelihoods=table, timings=timings,
                         command=command, bayes_runs=bayes_runs, progress=progress)  # fmt: skip
    return results, index
