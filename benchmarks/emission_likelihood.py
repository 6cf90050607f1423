"""A likelihood written as its emission alone, against the same likelihood written by hand.

`palpate.testing.DiagonalGaussianEmission` is `GaussianLikelihood`'s diagonal Gaussian as an
`EmissionLikelihood`: its fast path is derived from the emission's ``log_prob``. Both are timed
per tap over all 1296 classes on the default test set's taps, as the fingertip gives them
(uint8 counts: the derived path tabulates each taxel's 256 counts) and as floats (every sample
under every class, chunked), one tap at a time (live perception) and 90 at once (`palpate
likelihood compare`).

    python benchmarks/emission_likelihood.py [--repeats N]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from palpate.io import datasets
from palpate.models import GaussianLikelihood
from palpate.testing import DiagonalGaussianEmission


def time_per_tap(log_likelihood, taps, batch, repeats):
    """Best of ``repeats`` of the mean time per tap (us) over ``taps`` in batches of ``batch``."""
    chunks = [taps[lo : lo + batch] for lo in range(0, len(taps) - batch + 1, batch)]
    jax.block_until_ready(log_likelihood(chunks[0]))  # compile
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for chunk in chunks:
            jax.block_until_ready(log_likelihood(chunk))
        best = min(best, (time.perf_counter() - start) / (len(chunks) * batch))
    return 1e6 * best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    train, test = datasets.default("train"), datasets.default("test")
    taps = test["taps"].values.reshape(-1, 100, 12)[::7][:180]  # uint8 counts
    hand, derived = GaussianLikelihood(), DiagonalGaussianEmission()
    hand_params, derived_params = hand.fit(train), derived.fit(train)
    print(f"device: {jax.devices()[0].device_kind}; {len(taps)} taps, 1296 classes")
    print(f"{'taps':>14} {'batch':>6} {'hand-written us':>16} {'derived us':>11} {'ratio':>6}")
    for dtype in (np.uint8, np.float32):
        for batch in (1, 90):
            typed = taps.astype(dtype)
            t_hand = time_per_tap(lambda x: hand.log_likelihood(hand_params, x), typed, batch,
                                  args.repeats)  # fmt: skip
            t_derived = time_per_tap(lambda x: derived.log_likelihood(derived_params, x), typed,
                                     batch, args.repeats)  # fmt: skip
            print(f"{np.dtype(dtype).name:>14} {batch:>6} {t_hand:>16.1f} {t_derived:>11.1f} "
                  f"{t_derived / t_hand:>6.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
