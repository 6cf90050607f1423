"""Filter throughput and one-tap latency, side by side with a vectorised NumPy version and with
dynamax's `hmm_filter`.

- throughput: `decide` on a batch of 10,000 posteriors over 1296 classes for 10 taps (moves
  between taps, a threshold no episode reaches), in class-updates per second, beside NumPy: from
  log-likelihoods, and from the same likelihoods scaled angle by angle
  (`palpate.inference.TapLikelihood`, as a table of recorded taps gives them: no exponential a
  class and tap), NumPy filtering the same factored belief (checked to agree with palpate);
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

from palpate.cores import cpu_ticks, stolen_note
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


def numpy_scale(log_lik):
    """A tap's log-likelihoods ``[batch, n_classes]`` scaled angle by angle, as
    `palpate.inference.tap_likelihood` scales them: ``(ratios [batch, n_classes] position-major,
    log_scales [batch, n_angles])``."""
    grid = log_lik.reshape(len(log_lik), CLASSES.n_angles, CLASSES.n_positions)
    scale = grid.max(-1)
    ratios = np.exp(grid - scale[..., None]).transpose(0, 2, 1)
    return ratios.reshape(log_lik.shape), scale


def numpy_decide(log_prior, liks, threshold, moves):
    """Tap by tap over the whole batch, vectorised, as `palpate.inference.decide` does it: the
    belief over the start classes, factored and laid out as palpate keeps it (the angles'
    log-probabilities, and each angle's positions as probabilities, position-major); each tap's
    likelihood gathered, a row of angles for each start position, where that position has moved
    to (past an end: the end's); the threshold on the angle marginal; the posterior folded onto
    the classes where the sensors are at the end. ``liks``: log-likelihoods ``[batch, n_taps,
    n_classes]``, scaled tap by tap (`numpy_scale`), or already scaled, ``(ratios [batch, n_taps,
    n_classes] position-major, log_scales [batch, n_taps, n_angles])``."""
    scaled = isinstance(liks, tuple)
    batch, n_taps, _ = (liks[0] if scaled else liks).shape
    a, k = CLASSES.n_angles, CLASSES.n_positions
    grid = np.exp(log_prior).reshape(a, k)
    log_angles = np.broadcast_to(np.log(grid.sum(-1)), (batch, a)).copy()
    positions = np.broadcast_to((grid / grid.sum(-1, keepdims=True)).T, (batch, k, a)).copy()
    moved = np.zeros(batch, int)
    done = np.zeros(batch, bool)
    for t in range(n_taps):
        ratios, log_scales = (liks[0][:, t], liks[1][:, t]) if scaled else numpy_scale(liks[:, t])
        moved = np.where(done, moved, moved + moves[:, t])
        seen = np.clip(np.arange(k) + moved[:, None], 0, k - 1)[:, :, None]  # rows, as palpate
        joint = positions * np.take_along_axis(ratios.reshape(batch, k, a), seen, 1)
        z = joint.sum(1)
        angles = log_angles + log_scales + np.log(z)
        angles -= logsumexp(angles, axis=-1, keepdims=True)
        positions = np.where(done[:, None, None], positions, joint / z[:, None, :])
        log_angles = np.where(done[:, None], log_angles, angles)
        done |= np.exp(log_angles).max(-1) > threshold
    belief = np.exp(log_angles)[..., None] * positions.transpose(0, 2, 1)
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
    scaled = tap_likelihood(device_liks)
    scaled_s = timed(lambda: decide(prior, scaled, 1.0, moves=device_moves).log_posterior, 3)
    few = slice(0, 50)  # the baselines compute what palpate does, or their times mean nothing
    ours = np.exp(decide(prior, device_liks[few], 1.0, moves=device_moves[few]).log_posterior)
    for liks in (log_liks[few], tuple(np.asarray(x[few]) for x in scaled)):
        theirs = np.exp(numpy_decide(np.asarray(prior), liks, 1.0, moves[few]))
        np.testing.assert_allclose(theirs, ours, atol=1e-5)
    numpy_s, numpy_scaled_s = (
        timed(lambda liks=liks: numpy_decide(np.asarray(prior), liks, 1.0, moves[:subset]), 1)
        * (args.batch / subset)
        for liks in (log_liks[:subset], tuple(np.asarray(x[:subset]) for x in scaled))
    )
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
    print(stolen_note(ticks))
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
