"""Filter throughput and one-tap latency, side by side with a straightforward NumPy version.

- throughput: `decide` on a batch of 10,000 posteriors over 1296 classes for 10 taps (moves
  between taps, a threshold no episode reaches), in class-updates per second;
- latency: one tap's histogram log-likelihood over all classes, then the Bayes update.

    python benchmarks/filter_throughput.py [--batch N] [--taps N]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from scipy.special import logsumexp

from palpate.inference import decide, update
from palpate.io import datasets
from palpate.models import ClassSpace, HistogramLikelihood

CLASSES = ClassSpace()


def numpy_decide(log_prior, log_liks, threshold, moves):
    """Tap by tap over the whole batch: shift, Bayes update, threshold on the angle marginal."""
    batch, n_taps, _ = log_liks.shape
    k = CLASSES.n_positions
    belief = np.broadcast_to(log_prior, (batch, CLASSES.n_classes)).copy()
    done = np.zeros(batch, bool)
    for t in range(n_taps):
        grid = np.exp(belief).reshape(batch, CLASSES.n_angles, k)
        target = np.clip(np.arange(k) + moves[:, t, None], 0, k - 1)  # [batch, k]
        moved = np.zeros_like(grid)
        for source in range(k):
            np.add.at(moved, (np.arange(batch), slice(None), target[:, source]), grid[:, :, source])
        with np.errstate(divide="ignore"):
            posterior = np.log(moved.reshape(batch, -1)) + log_liks[:, t]
        posterior -= logsumexp(posterior, axis=-1, keepdims=True)
        belief = np.where(done[:, None], belief, posterior)
        angle = np.exp(belief).reshape(batch, CLASSES.n_angles, k).sum(-1)
        done |= angle.max(-1) > threshold
    return belief


def numpy_tap(log_probs, low, width, tap):
    bins = np.clip(((tap - low) // width).astype(int), 0, log_probs.shape[-1] - 1)
    counts = np.zeros((12, log_probs.shape[-1]))
    np.add.at(counts, (np.arange(12), bins), 1.0)
    log_lik = log_probs.reshape(-1, counts.size) @ counts.ravel() / 1200
    joint = np.full(CLASSES.n_classes, -np.log(CLASSES.n_classes)) + log_lik
    return joint - logsumexp(joint)


def timed(fn, repeat):
    fn()  # compile / warm up
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--taps", type=int, default=10)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    log_liks = rng.normal(scale=0.05, size=(args.batch, args.taps, CLASSES.n_classes))
    log_liks = log_liks.astype(np.float32)
    moves = rng.integers(-2, 3, size=(args.batch, args.taps))
    prior = CLASSES.log_prior()
    updates = args.batch * args.taps * CLASSES.n_classes

    palpate_s = timed(lambda: decide(prior, log_liks, 1.0, moves=moves).log_posterior, 3)
    subset = max(args.batch // 10, 1)
    numpy_s = timed(lambda: numpy_decide(np.asarray(prior), log_liks[:subset], 1.0,
                                         moves[:subset]), 1) * args.batch / subset  # fmt: skip

    train = datasets.default("train")
    likelihood = HistogramLikelihood()
    params = likelihood.fit(train)
    tap = train["taps"].values[10, 45]
    uniform = prior

    def palpate_tap():
        return update(uniform, likelihood.log_likelihood(params, tap))[0]

    latency_s = timed(palpate_tap, 200)
    log_probs, low, width = (np.asarray(p, np.float64) for p in params)
    numpy_latency_s = timed(lambda: numpy_tap(log_probs, low, width, tap.astype(float)), 50)

    print(f"{'measure':<52}{'palpate':>12}{'NumPy':>12}{'ratio':>8}")
    print(
        f"{'throughput, class-updates/s (decide, with moves)':<52}"
        f"{updates / palpate_s:>12.3g}{updates / numpy_s:>12.3g}{numpy_s / palpate_s:>8.1f}"
    )
    print(
        f"{'one tap: histogram likelihood + update, ms':<52}"
        f"{latency_s * 1e3:>12.3f}{numpy_latency_s * 1e3:>12.3f}"
        f"{numpy_latency_s / latency_s:>8.1f}"
    )
    print(
        f"(batch {args.batch} x {args.taps} taps x {CLASSES.n_classes} classes; NumPy "
        f"throughput timed on {subset} episodes; aims: 1e9 class-updates/s, 1 ms a tap)"
    )


if __name__ == "__main__":
    main()
