"""Time the paper's protocol for active perception: contour following, 10,000 runs x 21
thresholds x 72 decisions, beside a straightforward NumPy loop of the same procedure timed on a
subset; prints both (extrapolated to the protocol) and their ratio.

    python benchmarks/contour_protocol.py [--runs N] [--numpy-runs N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.special import logsumexp

from palpate.exploration import PAPER_THRESHOLDS, DatasetEnvironment, run_experiment
from palpate.io import datasets
from palpate.models import ClassSpace, GaussianLikelihood
from palpate.world import Circle

CLASSES = ClassSpace()
PROTOCOL_RUNS = 10_000


def numpy_run(rng, table, threshold, circle, n_decisions=72, max_taps=50):
    """One run, decision by decision and tap by tap, on the circle."""
    a0 = rng.uniform(0, 2 * np.pi)
    r = circle.radius_mm + rng.uniform(-4.5, 4.5)
    xy = np.array([circle.centre_x_mm + r * np.cos(a0), circle.centre_y_mm + r * np.sin(a0)])
    step = circle.perimeter_mm / 72
    errors, taps = [], []
    for _ in range(n_decisions):
        belief = np.full((72, 18), -np.log(1296.0))
        used = 0
        while used < max_taps:
            used += 1
            d = xy - [circle.centre_x_mm, circle.centre_y_mm]
            angle = np.degrees(np.arctan2(d[1], d[0])) % 360
            displacement = np.clip(np.hypot(*d) - circle.radius_mm + 9.0, 0, 17.8)
            true_a, true_k = int(np.round(angle / 5)) % 72, min(int(displacement), 17)
            belief = belief + table[true_a, 5 * true_k + rng.integers(5)].reshape(72, 18)
            belief -= logsumexp(belief)
            probs = np.exp(belief)
            a_hat, k_hat = probs.sum(1).argmax(), probs.sum(0).argmax()
            if probs.sum(1).max() > threshold:
                break
            move = 9 - k_hat
            xy = xy + move * np.array(
                [np.cos(np.radians(5 * a_hat)), np.sin(np.radians(5 * a_hat))]
            )
            shifted = np.full_like(probs, 0.0)
            for k in range(18):
                shifted[:, min(max(k + move, 0), 17)] += probs[:, k]
            with np.errstate(divide="ignore"):
                belief = np.log(shifted)
        errors.append(min((a_hat - true_a) % 72, (true_a - a_hat) % 72) * 5)
        taps.append(used)
        tangent = np.radians(5 * a_hat + 90)
        xy = xy + step * np.array([np.cos(tangent), np.sin(tangent)])
    return np.mean(errors), np.mean(taps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=PROTOCOL_RUNS, help="runs timed in palpate")
    parser.add_argument("--numpy-runs", type=int, default=2, help="runs timed in NumPy")
    args = parser.parse_args()
    train, test = (datasets.default(split) for split in datasets.SPLITS)
    likelihood = GaussianLikelihood(covariance="full")
    params = likelihood.fit(train)
    environment = DatasetEnvironment(test)
    thresholds = np.asarray(PAPER_THRESHOLDS)

    start = time.perf_counter()
    results = run_experiment(likelihood, params, environment, thresholds=thresholds,
                             n_runs=args.runs, progress=False)  # fmt: skip
    palpate_s = (time.perf_counter() - start) * PROTOCOL_RUNS / args.runs

    table = np.asarray(environment.log_likelihood_table(likelihood, params))
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    numpy_taps = [numpy_run(rng, table, b, Circle())[1] for _ in range(args.numpy_runs)
                  for b in thresholds]  # fmt: skip
    numpy_s = (time.perf_counter() - start) * PROTOCOL_RUNS / args.numpy_runs

    scale = "" if args.runs == PROTOCOL_RUNS else f" (timed on {args.runs} runs, extrapolated)"
    print(f"paper's protocol: {PROTOCOL_RUNS} runs x {len(thresholds)} thresholds x 72 decisions")
    print(f"palpate run_experiment: {palpate_s:9.0f} s{scale}")
    print(f"NumPy loop:             {numpy_s:9.0f} s (timed on {args.numpy_runs} runs, "
          "extrapolated)")  # fmt: skip
    print(f"ratio: {numpy_s / palpate_s:.1f}x; mean taps, palpate {float(results.taps.mean()):.2f}"
          f" / NumPy {np.mean(numpy_taps):.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
