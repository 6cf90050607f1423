"""Time the paper's protocol: contour following, 10,000 runs x 21 thresholds x 72 decisions for
each of the three strategies, with the defaults' likelihood (the histogram) on the default
datasets; beside it, active perception alone in palpate and in a vectorised NumPy
implementation of the same procedure (the runs of a threshold in lockstep, the filter over the
classes where each decision began), both timed on a subset and extrapolated to the protocol.

    python benchmarks/contour_protocol.py [--runs SMALL LARGE] [--numpy-runs N] [--lanes N]
        [--runs-per-call N]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from palpate.cores import cpu_ticks, stolen_note
from palpate.exploration import PAPER_THRESHOLDS, DatasetEnvironment, run_experiment
from palpate.exploration.contour import START_SPREAD_MM
from palpate.exploration.experiment import call_plan
from palpate.io import datasets
from palpate.io.results import stream_results
from palpate.models import ClassSpace, HistogramLikelihood
from palpate.world import Circle

CLASSES = ClassSpace()
PROTOCOL_RUNS = 10_000


def numpy_runs(rng, table, threshold, circle, n_runs, n_decisions=72, max_taps=50):
    """Active perception: ``n_runs`` runs at one threshold, their taps in lockstep, the sensor
    moved along the edge's normal (`palpate reproduce`'s default); returns the mean taps of a
    decision."""
    a, k = CLASSES.n_angles, CLASSES.n_positions
    centre = np.array([circle.centre_x_mm, circle.centre_y_mm])
    start = rng.uniform(0, 2 * np.pi, n_runs)
    radius = circle.radius_mm + rng.uniform(-START_SPREAD_MM, START_SPREAD_MM, n_runs)
    xy = centre + radius[:, None] * np.stack([np.cos(start), np.sin(start)], -1)
    runs, total_taps = np.arange(n_runs), 0
    for _ in range(n_decisions):
        belief = np.full((n_runs, a, k), 1.0 / CLASSES.n_classes)
        taps, done = np.zeros(n_runs, int), np.zeros(n_runs, bool)
        moved, angle_hat = np.zeros(n_runs, int), np.zeros(n_runs, int)
        while not done.all():
            d = xy - centre
            normal = np.arctan2(d[:, 1], d[:, 0])  # the edge's, which the move goes along
            angle = np.round(np.degrees(normal) / 5).astype(int) % a
            offset = np.hypot(d[:, 0], d[:, 1]) - circle.radius_mm
            nearest = np.round(np.clip(offset + 9.0, 0, 17.8) / 0.2).astype(int)
            recorded = np.clip(nearest - 1, 0, 87) + rng.integers(3, size=n_runs)
            log_lik = table[angle, recorded]
            seen = np.clip(np.arange(k) + moved[:, None], 0, k - 1)[:, None, :]
            lik = np.take_along_axis(np.exp(log_lik - log_lik.max(-1, keepdims=True)).reshape(
                -1, a, k), seen, -1)  # fmt: skip
            posterior = belief * lik
            posterior /= posterior.sum((1, 2), keepdims=True)
            live = ~done
            belief[live], taps = posterior[live], taps + live
            angle_marginal = belief.sum(-1)
            angle_hat = np.where(live, angle_marginal.argmax(-1), angle_hat)
            position_hat = belief.sum(1).argmax(-1) + moved
            done |= (angle_marginal[runs, angle_hat] > threshold) | (taps >= max_taps)
            move = np.where(done, 0, 9 - position_hat)
            moved = moved + move
            xy = xy + move[:, None] * np.stack([np.cos(normal), np.sin(normal)], -1)
        total_taps += taps.sum()
        tangent = np.radians(5.0 * angle_hat + 90)
        xy = xy + circle.perimeter_mm / a * np.stack([np.cos(tangent), np.sin(tangent)], -1)
    return total_taps / (n_runs * n_decisions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, nargs=2, default=(100, 1000),
                        metavar=("SMALL", "LARGE"),
                        help="the two numbers of runs palpate is timed on")  # fmt: skip
    parser.add_argument("--numpy-runs", type=int, default=20, help="runs timed in NumPy")
    parser.add_argument("--lanes", type=int, default=None,
                        help="palpate's lanes a call (default: the device's)")  # fmt: skip
    parser.add_argument("--runs-per-call", type=int, default=None,
                        help="palpate's jobs a call at most (default: the device's)")  # fmt: skip
    args = parser.parse_args()
    plan = call_plan(jax.default_backend(), args.lanes, args.runs_per_call)
    train, test = (datasets.default(split) for split in datasets.SPLITS)
    likelihood = HistogramLikelihood()
    params = likelihood.fit(train)
    environment = DatasetEnvironment(test)
    thresholds = np.asarray(PAPER_THRESHOLDS)
    ticks = cpu_ticks()  # the share the hypervisor takes moves every figure below

    def palpate(strategies, n_runs):
        """As `palpate reproduce` runs them, the results streamed to a file: seconds (each size
        compiles its own programs, as a reproduction does) and mean taps."""
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            results = run_experiment(likelihood, params, environment, strategies=strategies,
                                     thresholds=thresholds, n_runs=n_runs, progress=False,
                                     n_lanes=plan.n_lanes, runs_per_call=plan.runs_per_call,
                                     store=stream_results(Path(out) / "results.nc"))  # fmt: skip
            return time.perf_counter() - start, float(results.taps.mean())

    def protocol(strategies):
        """Seconds at each of the two sizes, and the protocol's, extrapolated on the line
        through them (a fixed cost, compilation and the likelihood table, and a cost a run)."""
        (small_s, _), (large_s, taps) = (palpate(strategies, n) for n in args.runs)
        per_run = (large_s - small_s) / (args.runs[1] - args.runs[0])
        return small_s, large_s, large_s + per_run * (PROTOCOL_RUNS - args.runs[1]), taps

    three = protocol(("active", "weighted_prior", "weighted_posterior"))
    active = protocol(("active",))
    table = np.asarray(environment.log_likelihood_table(likelihood, params))
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    numpy_taps = [numpy_runs(rng, table, b, Circle(), args.numpy_runs) for b in thresholds]
    numpy_s = (time.perf_counter() - start) * PROTOCOL_RUNS / args.numpy_runs

    print(f"device: {jax.devices()[0].device_kind}")
    print(stolen_note(ticks))
    print(f"paper's protocol: {PROTOCOL_RUNS} runs x {len(thresholds)} thresholds x 72 "
          f"decisions; palpate timed on {args.runs[0]} and {args.runs[1]} runs and extrapolated "
          f"on the line through them (compilation once), NumPy on {args.numpy_runs} runs, "
          "scaled")  # fmt: skip
    print(f"palpate's calls: {plan.n_lanes} lanes (a call's jobs where fewer), at most "
          f"{plan.runs_per_call} jobs a call, {plan.workers} at once")  # fmt: skip
    for name, (small_s, large_s, protocol_s, _) in (("three strategies", three),
                                                   ("active perception", active)):  # fmt: skip
        print(f"palpate, {name + ':':<20} {protocol_s / 60:8.1f} min   (timed: {small_s:.1f} s "
              f"at {args.runs[0]} runs, {large_s:.1f} s at {args.runs[1]})")  # fmt: skip
    print(f"NumPy, active perception:     {numpy_s / 60:8.1f} min")
    print(f"ratio (active): {numpy_s / active[2]:.1f}x; mean taps of a decision, palpate "
          f"{active[3]:.2f} / NumPy {np.mean(numpy_taps):.2f}")  # fmt: skip
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux
    print(f"peak resident memory of this process: {peak_gb:.2f} GiB (at {args.runs[1]} runs)")


if __name__ == "__main__":
    main()
