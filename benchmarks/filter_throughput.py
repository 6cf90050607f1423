"""Filter throughput and one-tap latency, side by side with a vectorised NumPy version and with
dynamax's `hmm_filter`.

- throughput: `decide` on a batch of 10,000 posteriors over 1296 classes for 10 taps (moves
  between taps, a threshold no episode reaches), in class-updates per second, beside NumPy: from
  log-likelihoods, and from the same likelihoods scaled angle by angle
  (`palpate.inference.TapLikelihood`, as a table of recorded taps gives them: no exponential a
  class and tap), NumPy then filtering the same factored belief;
- throughput without moves (the sensor stays put), beside dynamax's `hmm_filter` with the
  identity as its dense transition matrix: dynamax has no shift of the classes, and a dense
  matrix per move (1296 x 1296 for every lane and tap) does not fit in memory at this batch;
- latency: one tap's histogram log-likelihood over all classes, then the Bayes update.

dynamax comes with the ``bench`` extra (``pip install -e '.[bench]'``); without it its column
is left empty.

    python benchmarks/filter_throughput.py [--batch N] [--taps N]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from scipy.special import logsumexp

from palpate.cores import cpu_ticks, stolen_since
from palpate.inference import decide, tap_likelihood, update
from palpate.io import datasets
from palpate.models import ClassSpace, HistogramLikelihood

CLASSES = ClassSpace()


def numpy_fold(belief, moved):
    """Beliefs over the start classes ``[batch, n_angles, n_positions]`` of sensors moved
    ``moved [batch]`` since, over the classes where they are now (past an end: the end's)."""
    k = CLASSES.n_positions
    now = np.clip(np.arange(k) + moved[:, None], 0, k - 1)  # [batch, start position]
    return np.einsum("bap,bpc->bac", belief, now[:, :, None] == np.arange(k))


def numpy_decide(log_prior, log_liks, threshold, moves):
    """Tap by tap over the whole batch, vectorised, as `palpate.inference` does it: the belief
    over the start classes, each tap's likelihood gathered where each class has moved to (past
    an end: the end's), Bayes update in probabilities, threshold on the angle marginal; the
    posterior folded onto the classes where the sensors are at the end."""
    batch, n_taps, _ = log_liks.shape
    a, k = CLASSES.n_angles, CLASSES.n_positions
    belief = np.broadcast_to(np.exp(log_prior).reshape(a, k), (batch, a, k)).copy()
    moved = np.zeros(batch, int)
    done = np.zeros(batch, bool)
    for t in range(n_taps):
        moved = np.where(done, moved, moved + moves[:, t])
        seen = np.clip(np.arange(k) + moved[:, None], 0, k - 1)[:, None, :]
        posterior = belief * np.exp(np.take_along_axis(log_liks[:, t].reshape(batch, a, k),
                                                       seen, -1))  # fmt: skip
        posterior /= posterior.sum((1, 2), keepdims=True)
        belief = np.where(done[:, None, None], belief, posterior)
        done |= belief.sum(-1).max(-1) > threshold
    with np.errstate(divide="ignore"):
        return np.log(numpy_fold(belief, moved).reshape(batch, -1))


def numpy_decide_scaled(log_prior, ratios, log_scales, threshold, moves):
    """`numpy_decide` on scaled likelihoods (``ratios [batch, n_taps, n_classes]``,
    ``log_scales [batch, n_taps, n_angles]``), the belief factored as `palpate.inference` keeps
    it: the angles' log-probabilities, and each angle's positions as probabilities."""
    batch, n_taps, _ = ratios.shape
    a, k = CLASSES.n_angles, CLASSES.n_positions
    grid = np.exp(log_prior).reshape(a, k)
    log_angles = np.broadcast_to(np.log(grid.sum(-1)), (batch, a)).copy()
    positions = np.broadcast_to(grid / grid.sum(-1, keepdims=True), (batch, a, k)).copy()
    moved = np.zeros(batch, int)
    done = np.zeros(batch, bool)
    for t in range(n_taps):
        moved = np.where(done, moved, moved + moves[:, t])
        seen = np.clip(np.arange(k) + moved[:, None], 0, k - 1)[:, None, :]
        joint = positions * np.take_along_axis(ratios[:, t].reshape(batch, a, k), seen, -1)
        z = joint.sum(-1)
        angles = log_angles + log_scales[:, t] + np.log(z)
        angles -= logsumexp(angles, axis=-1, keepdims=True)
        positions = np.where(done[:, None, None], positions, joint / z[..., None])
        log_angles = np.where(done[:, None], log_angles, angles)
        done |= np.exp(log_angles).max(-1) > threshold
    belief = np.exp(log_angles)[..., None] * positions
    with np.errstate(divide="ignore"):
        return np.log(numpy_fold(belief, moved).reshape(batch, -1))


def numpy_tap(log_probs, low, width, tap):
    bins = np.clip(((tap - low) // width).astype(int), 0, log_probs.shape[-1] - 1)
    counts = np.zeros((12, log_probs.shape[-1]))
    np.add.at(counts, (np.arange(12), bins), 1.0)
    log_lik = log_probs.reshape(-1, counts.size) @ counts.ravel() / 1200
    joint = np.full(CLASSES.n_classes, -np.log(CLASSES.n_classes)) + log_lik
    return joint - logsumexp(joint)


def dynamax_filter(log_liks):
    """dynamax's forward filter of every episode ``[batch, n_taps, n_classes]`` from a flat
    prior, the sensor put (the identity as the transition); the filtered log posteriors, or
    None without dynamax."""
    try:
        from dynamax.hidden_markov_model import hmm_filter
    except ImportError:
        return None
    n = CLASSES.n_classes
    flat, stay = jax.numpy.full(n, 1.0 / n), jax.numpy.eye(n)
    episodes = jax.jit(jax.vmap(lambda ll: hmm_filter(flat, stay, ll).filtered_probs))
    return lambda: episodes(log_liks)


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
    ticks = cpu_ticks()  # the share the hypervisor takes moves every figure below
    log_liks = rng.normal(scale=0.05, size=(args.batch, args.taps, CLASSES.n_classes))
    log_liks = log_liks.astype(np.float32)
    moves = rng.integers(-2, 3, size=(args.batch, args.taps))
    prior = CLASSES.log_prior()
    updates = args.batch * args.taps * CLASSES.n_classes

    # on the device once, as a caller holding JAX arrays has them (not copied at every call)
    device_liks, device_moves = jax.numpy.asarray(log_liks), jax.numpy.asarray(moves)
    palpate_s = timed(lambda: decide(prior, device_liks, 1.0, moves=device_moves).log_posterior, 3)
    subset = max(args.batch // 10, 1)
    numpy_s = timed(lambda: numpy_decide(np.asarray(prior), log_liks[:subset], 1.0,
                                         moves[:subset]), 1) * args.batch / subset  # fmt: skip
    scaled = tap_likelihood(device_liks)
    scaled_s = timed(lambda: decide(prior, scaled, 1.0, moves=device_moves).log_posterior, 3)
    ratios, log_scales = (np.asarray(x[:subset]) for x in scaled)
    numpy_scaled_s = timed(lambda: numpy_decide_scaled(np.asarray(prior), ratios, log_scales,
                                                       1.0, moves[:subset]),
                           1) * args.batch / subset  # fmt: skip
    put_s = timed(lambda: decide(prior, device_liks, 1.0).log_posterior, 3)
    dynamax = dynamax_filter(jax.numpy.asarray(log_liks[:subset]))
    dynamax_s = None if dynamax is None else timed(dynamax, 1) * args.batch / subset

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

    print(f"device: {jax.devices()[0].device_kind}")
    stolen = stolen_since(ticks)
    print(f"CPU stolen by the hypervisor meanwhile: "
          f"{'unknown' if stolen is None else f'{stolen:.0%}'}")  # fmt: skip
    print(f"{'measure':<52}{'palpate':>12}{'NumPy':>12}{'ratio':>8}{'dynamax':>12}{'ratio':>8}")
    for name, ours, theirs in (("log", palpate_s, numpy_s), ("scaled", scaled_s, numpy_scaled_s)):
        print(
            f"{f'throughput, class-updates/s (decide, moves, {name})':<52}"
            f"{updates / ours:>12.3g}{updates / theirs:>12.3g}{theirs / ours:>8.1f}"
        )
    peer = ("" if dynamax_s is None else
            f"{'':>12}{'':>8}{updates / dynamax_s:>12.3g}{dynamax_s / put_s:>8.1f}")  # fmt: skip
    print(f"{'throughput, class-updates/s (decide, no moves)':<52}{updates / put_s:>12.3g}{peer}")
    print(
        f"{'one tap: histogram likelihood + update, ms':<52}"
        f"{latency_s * 1e3:>12.3f}{numpy_latency_s * 1e3:>12.3f}"
        f"{numpy_latency_s / latency_s:>8.1f}"
    )
    print(
        f"(batch {args.batch} x {args.taps} taps x {CLASSES.n_classes} classes; NumPy "
        f"and dynamax throughput timed on {subset} episodes; aims: 1e9 class-updates/s, 1 ms a "
        "tap)"
    )


if __name__ == "__main__":
    main()
