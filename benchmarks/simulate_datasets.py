"""Time the simulation of both default datasets (target: under 60 s on 2 cores).

Prints, side by side: palpate's collection procedure tap by tap through the simulated platform
(`collect`, what a real rig runs), the batched simulated collection (`datasets.simulate`, what
`palpate dataset simulate` runs: the same plan, one session each), and a straightforward NumPy
implementation of the same physics, timed on a subset and extrapolated.

    python benchmarks/simulate_datasets.py [--reference-taps N]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from palpate.io import collect, datasets
from palpate.models import ClassSpace
from palpate.world import Circle, FingertipParams, SimulatedPlatform
from palpate.world.fingertip import _press_profile, _receptive_field, taxel_positions_mm


def numpy_tap(params: FingertipParams, rng: np.random.Generator, angle_deg, offset_mm):
    """One tap, sample by sample and taxel by taxel, with no tabulation or vectorisation tricks."""
    offsets, weights = _receptive_field(params)
    depth = params.depth_mm + params.depth_sd_mm * rng.normal()
    offset_mm = offset_mm + params.placement_sd_mm * rng.normal()
    onset = params.rest_s + params.onset_sd_s * rng.normal()
    profile = np.asarray(_press_profile(params, onset))
    normal = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    rest = np.asarray(params.rest_counts) + params.baseline_sd_counts * rng.normal(size=12)
    tap = np.empty((params.n_samples, params.n_taxels), np.uint8)
    for i, centre in enumerate(taxel_positions_mm(params)):
        points = centre + offsets
        over = np.clip(0.5 - (points @ normal + offset_mm) / params.quadrature_mm, 0.0, 1.0)
        gap = (points**2).sum(-1) / (2 * params.tip_radius_mm)
        for t in range(params.n_samples):
            pressure = np.sum(weights * over * np.maximum(depth * profile[t] - gap, 0.0))
            response = params.full_scale_counts * (1 - np.exp(-pressure / params.saturation_mm))
            noise = params.noise_sd_counts * rng.normal()
            counts = rest[i] - params.taxel_gain[i] * response + noise
            tap[t, i] = np.clip(np.round(counts), 0, 255)
    return tap


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference-taps", type=int, default=200)
    args = parser.parse_args()
    classes = ClassSpace()
    n_taps = 2 * classes.n_angles * classes.n_positions * classes.steps_per_position

    start = time.perf_counter()
    for seed in (0, 1):
        platform = SimulatedPlatform(jax.random.PRNGKey(seed))
        collect(platform, Circle(), classes, progress=False)
    collection_s = time.perf_counter() - start

    datasets.simulate("train", seed=9)  # compile
    start = time.perf_counter()
    for split in datasets.SPLITS:
        datasets.simulate(split)
    batched_s = time.perf_counter() - start

    rng = np.random.default_rng(0)
    poses = rng.uniform([0, -9], [360, 9], size=(args.reference_taps, 2))
    start = time.perf_counter()
    for angle, offset in poses:
        numpy_tap(FingertipParams(), rng, angle, offset)
    reference_s = (time.perf_counter() - start) / args.reference_taps * n_taps

    print(f"device: {jax.devices()[0].device_kind}")
    print(f"both default datasets: {n_taps} taps of 100 samples x 12 taxels")
    print(f"{'implementation':<48}{'seconds':>10}{'taps/s':>12}")
    for name, seconds in (
        ("palpate collect, tap by tap through the platform", collection_s),
        ("palpate datasets.simulate (batched, jit, vmap)", batched_s),
        (f"NumPy reference (extrapolated from {args.reference_taps} taps)", reference_s),
    ):
        print(f"{name:<48}{seconds:>10.1f}{n_taps / seconds:>12.0f}")
    print(f"target: under 60 s for both datasets; reached {batched_s:.1f} s")


if __name__ == "__main__":
    main()
