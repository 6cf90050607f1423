"""What the adaptive strategies' forward model had to learn, and what it learnt: the angle
shifts from one decision to the next, true and decided, the bias of perception at each
orientation that shapes the decided ones, and the forward model's shift Delta (Eq. 13-18)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import xarray as xr

from palpate.models.classes import ClassSpace

__all__ = ["shift_summary"]


def _signed(shift, n: int):
    """Class shifts modulo ``n`` as signed numbers in ``[-n/2, n/2)``."""
    return (shift + n // 2) % n - n // 2


def _fraction(hit, counted) -> float:
    return float(hit[counted].mean()) if counted.any() else np.nan


def shift_summary(results: xr.Dataset, classes: ClassSpace = ClassSpace()) -> pd.DataFrame:
    """Per strategy and threshold, over every run's pairs of consecutive decisions:

    - ``true_shift``: the mean true angle-class shift from a decision to the next (one class on
      the default circle, whose tangent step is one class of its perimeter);
    - ``decided_same``: the fraction of pairs decided on the same angle class (a shift of 0);
    - ``decided_mode``: the most common decided shift;
    - ``bias_sd``: the standard deviation, over the angle classes, of the mean signed class error
      of the decisions on the band at that true class: how far perception of one orientation
      errs the same way in every run (a recorded test set serves every run the same taps);
    - ``delta_true``, ``delta_zero``: the fractions of the decisions with a prediction whose
      Delta is the true shift into them, or 0 (NaN for a strategy without predictions);
    - ``delta_last``: the fraction whose Delta is the decided shift between the two decisions
      before (the latest pair the forward model learnt from; for the weighted posterior its
      decisions are Eq. 12's mixtures, not the posteriors Delta learnt from).

    Args:
        results: `palpate.exploration.run_experiment` results, at least 3 decisions a run.
    """
    if results.sizes["decision"] < 3:
        raise ValueError("shift_summary needs runs of at least 3 decisions")
    n, step = classes.n_angles, classes.angle_step_deg
    rows = []
    for strategy in results.strategy.values:
        for threshold in results.threshold.values:
            r = results.sel(strategy=strategy, threshold=threshold)
            decided = np.round(r.angle_deg.values / step).astype(int) % n  # [run, decision]
            true = np.round(r.true_angle_deg.values / step).astype(int) % n
            true_shift = _signed(np.diff(true, axis=-1), n)
            decided_shift = _signed(np.diff(decided, axis=-1), n)
            on = ~r.lost.values.astype(bool)
            errors = pd.Series(_signed(decided - true, n)[on]).groupby(true[on])
            delta = r.delta.values  # NaN before the forward model predicts
            rows.append({
                "strategy": str(strategy), "threshold": float(threshold),
                "true_shift": float(true_shift.mean()),
                "decided_same": float((decided_shift == 0).mean()),
                "decided_mode": int(pd.Series(decided_shift.ravel()).mode().iloc[0]),
                "bias_sd": float(errors.mean().std(ddof=0)),
                "delta_true": _fraction(delta[:, 1:] == true_shift, ~np.isnan(delta[:, 1:])),
                "delta_zero": _fraction(delta == 0, ~np.isnan(delta)),
                "delta_last": _fraction(delta[:, 2:] == decided_shift[:, :-1],
                                        ~np.isnan(delta[:, 2:])),
            })  # fmt: skip
    return pd.DataFrame(rows)
