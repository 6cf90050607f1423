"""Latency of the live loop, from a tap's last CAN frame to its decision, side by side with a
straightforward implementation.

Both receive the same simulated fingertip's frames over a virtual CAN bus and time from the
arrival of the tap's last frame (a listener's ``perf_counter``) to a decision:

- palpate: `run_live` on `simulated_rig` (a `CanFingertip` decoding frame by frame as they
  arrive; one jitted step of likelihood, filter and decision rule; the strategy's conclusion),
  without and with the session's picture (`SessionPicture`, redrawn after each decision by a
  process of its own);
- straightforward: the frames of a tap buffered, then decoded at once (`decode_frames`), the
  likelihood of every class with SciPy (gaussian-full) or `filter_throughput.numpy_tap`
  (histogram), a NumPy Bayes update and angle marginal.

The simulated fingertip sends a tap's frames in one burst, so both include decoding the whole
tap after its last frame arrives; a live 50 Hz stream is decoded as it comes.

    python benchmarks/live_latency.py [--decisions N] [--likelihood gaussian-full|histogram]
"""

from __future__ import annotations

import argparse
import queue
import tempfile
import time
import uuid
from pathlib import Path

import can
import jax
import numpy as np
from filter_throughput import numpy_tap  # the same plain histogram tap, in the same directory
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from palpate.adaptation import strategy_named
from palpate.io import datasets
from palpate.io.can import decode_frames
from palpate.io.live import LivePerception, run_live
from palpate.io.picture import SessionPicture
from palpate.io.rig import PublishingTapper, simulated_rig
from palpate.models import ClassSpace, likelihood_named
from palpate.world.objects import Circle
from palpate.world.platform import SimulatedPlatform

CLASSES = ClassSpace()


def numpy_posterior(name, params):
    """A tap's log posterior from a flat prior, written the obvious way."""
    if name == "histogram":
        log_probs, low, width = (np.asarray(p, np.float64) for p in params)
        return lambda tap: numpy_tap(log_probs, low, width, tap)
    loc = np.asarray(params.loc, np.float64).reshape(-1, 12)
    tril = np.asarray(params.scale_tril, np.float64).reshape(-1, 12, 12)
    covariances = tril @ np.swapaxes(tril, -1, -2)

    def posterior(tap):
        log_lik = np.array([multivariate_normal.logpdf(tap, m, c).mean() / 12
                            for m, c in zip(loc, covariances, strict=True)])  # fmt: skip
        return log_lik - logsumexp(log_lik)  # a flat prior cancels out

    return posterior


def straightforward(name, params, n_decisions, start):
    """Latencies (ms): buffer a tap's frames, decode them, then classify it from a flat prior."""
    posterior, frames = numpy_posterior(name, params), queue.SimpleQueue()
    channel = uuid.uuid4().hex
    sender, receiver = (can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
                        for _ in range(2))  # fmt: skip
    listener = can.Notifier(receiver, [lambda m: frames.put((time.perf_counter(), m))])
    world = SimulatedPlatform(jax.random.PRNGKey(0), start_mm=start)
    tapper = PublishingTapper(sender, world.tap, rest_after=0)
    latencies = []
    try:
        for _ in range(n_decisions):
            tapper.tap()
            received = [frames.get(timeout=1.0) for _ in range(200)]
            tap = decode_frames(m for _, m in received).samples.astype(float)
            belief = np.exp(posterior(tap))
            angle = belief.reshape(CLASSES.n_angles, -1).sum(-1).argmax()
            latencies.append(1e3 * (time.perf_counter() - received[-1][0]))
            assert 0 <= angle < CLASSES.n_angles
    finally:
        listener.stop()
        sender.shutdown()
        receiver.shutdown()
    return np.array(latencies)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=60)
    parser.add_argument("--likelihood", default="gaussian-full",
                        choices=["gaussian-full", "histogram"])  # fmt: skip
    args = parser.parse_args()
    likelihood = likelihood_named(args.likelihood)
    params = likelihood.fit(datasets.default("train"))
    circle = Circle()
    start = circle.point(0.0, 0.0)
    perception = LivePerception(likelihood, params, strategy_named("weighted_prior", "bayes"),
                                threshold=0.5)  # fmt: skip
    perception.warm_up()

    def latencies(picture=None):
        with simulated_rig(jax.random.PRNGKey(0), start_mm=start, stimulus=circle) as rig:
            decisions = run_live(rig, perception, n_decisions=args.decisions, picture=picture)
        return np.array([d.latency_ms for d in decisions])

    ours = latencies()
    with tempfile.TemporaryDirectory() as directory:
        with SessionPicture(Path(directory) / "path.png", circle) as picture:
            drawn = latencies(picture)
        assert picture.error is None, picture.error
    plain = straightforward(args.likelihood, params, min(args.decisions, 20), start)

    print(f"device: {jax.devices()[0].device_kind}")
    print(f"{'last frame -> decision, ms (' + args.likelihood + ')':<44}"
          f"{'palpate':>10}{'+picture':>10}{'plain':>10}{'ratio':>8}")  # fmt: skip
    for label, stat in (("median", np.median), ("95th percentile", lambda x: np.percentile(x, 95))):
        print(f"{label:<44}{stat(ours):>10.2f}{stat(drawn):>10.2f}{stat(plain):>10.2f}"
              f"{stat(plain) / stat(ours):>8.1f}")  # fmt: skip
    print(
        f"({len(ours)} decisions by palpate, without and with path.png redrawn after each; "
        f"{len(plain)} by the plain loop; ratio: plain / palpate; aim: 5 ms median)"
    )


if __name__ == "__main__":
    main()
