"""Comparing likelihoods on held-out data: fit, held-out log-likelihood, one-tap errors."""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import numpy as np
import pandas as pd
import xarray as xr
from tqdm.auto import tqdm

from palpate.inference import map_estimate, update
from palpate.models import LIKELIHOODS, ClassSpace, likelihood_named
from palpate.models.data import N_SAMPLES, N_TAXELS, validate

__all__ = ["compare_likelihoods", "write_comparison"]


def compare_likelihoods(
    train: xr.Dataset,
    test: xr.Dataset,
    likelihoods=tuple(LIKELIHOODS),
    classes: ClassSpace = ClassSpace(),
    *,
    batch: int = 90,
    progress: bool = True,
) -> pd.DataFrame:
    """Fit each likelihood on ``train`` and score it on every tap of ``test``.

    Args:
        likelihoods: names (see `palpate.models.LIKELIHOODS`) or `Likelihood` objects.
        batch: test taps scored at once (bounds memory).

    Returns:
        one row per likelihood: ``fit_s``; ``held_out_log_lik``, the mean log-density per count
        of each sample and taxel at the tap's true class (nats); and the mean absolute one-tap
        errors of the MAP estimate from a uniform prior (its decision performance),
        ``angle_error_deg`` and ``position_error_mm``; each with its standard error over test
        taps (``*_se``).
    """
    validate(test, classes, source="test dataset")
    taps = test["taps"].values.reshape(-1, N_SAMPLES, N_TAXELS)
    steps = classes.n_positions * classes.steps_per_position
    angle_true = np.repeat(np.arange(classes.n_angles), steps)
    position_true = np.tile(np.arange(steps) // classes.steps_per_position, classes.n_angles)
    true_class = np.asarray(classes.index(position_true, angle_true))
    log_uniform = np.full(classes.n_classes, -np.log(classes.n_classes), np.float32)

    rows = []
    for item in tqdm(likelihoods, desc="likelihoods", disable=not progress):
        likelihood = likelihood_named(item) if isinstance(item, str) else item
        start = time.perf_counter()
        params = jax.block_until_ready(likelihood.fit(train, classes))
        fit_s = time.perf_counter() - start
        held_out, angle_hat, position_hat = [], [], []
        for lo in range(0, len(taps), batch):
            log_lik = likelihood.log_likelihood(params, taps[lo : lo + batch])
            truth = true_class[lo : lo + batch, None]
            held_out.append(np.take_along_axis(np.asarray(log_lik), truth, 1)[:, 0])
            a, p = map_estimate(update(log_uniform, log_lik)[0], classes)
            angle_hat.append(np.asarray(a))
            position_hat.append(np.asarray(p))
        per_value = np.concatenate(held_out) / (N_SAMPLES * N_TAXELS * likelihood.scale)
        angle_deg, position_mm = classes.class_errors(np.concatenate(angle_hat),
                                                      np.concatenate(position_hat), angle_true,
                                                      position_true)  # fmt: skip
        rows.append({
            "likelihood": getattr(likelihood, "name", type(likelihood).__name__),
            "fit_s": fit_s,
            "held_out_log_lik": float(per_value.mean() + likelihood.log_density_offset(params)),
            "held_out_log_lik_se": _standard_error(per_value),
            "angle_error_deg": float(angle_deg.mean()),
            "angle_error_deg_se": _standard_error(angle_deg),
            "position_error_mm": float(position_mm.mean()),
            "position_error_mm_se": _standard_error(position_mm),
        })  # fmt: skip
    return pd.DataFrame(rows).set_index("likelihood")


def _standard_error(x) -> float:
    return float(np.std(x, ddof=1) / np.sqrt(len(x)))


def write_comparison(table: pd.DataFrame, out_dir, stem: str = "likelihoods") -> list[Path]:
    """Write the comparison as CSV and JSON under ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv, js = out / f"{stem}.csv", out / f"{stem}.json"
    table.to_csv(csv)
    js.write_text(json.dumps(table.reset_index().to_dict(orient="records"), indent=2))
    return [csv, js]
