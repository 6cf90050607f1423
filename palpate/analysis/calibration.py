"""Calibration of the simulated world to the paper's Figure 5 (active perception only).

The free parameters are those the paper does not fix: the fingertip's noise, jitter, press and
foam, its session spreads, and the histogram's smoothing. Each has a range that is physically
plausible for an iCub fingertip on this rig (`FREE`, with the reason for each range). The
objective compares active perception's mean errors and reaction time with the paper's anchors
(`palpate.analysis.paper.ANCHORS`) on a log scale, and penalises decisions capped at
``max_taps`` and errors that rise with the threshold. Every evaluation uses the same datasets'
seed and the same run keys (common random numbers), so the objective is a deterministic
function of the parameters and a search compares parameters, not noise. The search is designed:
a fixed start (`INITIAL`) and a scrambled Sobol design over the ranges, then Nelder-Mead from
the best of them, all in the unit cube of the ranges. It is deterministic: its output is the
committed defaults exactly.

The adaptive strategies are never looked at here: Figures 7-9 stay a prediction.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import xarray as xr
from scipy import optimize, stats
from tqdm.auto import tqdm

from palpate.analysis.figures import plot_calibration
from palpate.analysis.paper import ANCHORS
from palpate.analysis.report import markdown_table
from palpate.exploration import DatasetEnvironment, run_experiment
from palpate.exploration.contour import START_SPREAD_MM
from palpate.inference import decide, map_estimate, update
from palpate.io import datasets
from palpate.models import ClassSpace, HistogramLikelihood
from palpate.models.data import N_SAMPLES
from palpate.world.fingertip import FingertipParams

__all__ = [
    "CALIBRATION_THRESHOLDS",
    "FREE",
    "INITIAL",
    "Calibration",
    "Free",
    "calibrate",
    "defaults",
    "fixed_pose",
    "measure",
    "objective",
    "rises",
    "session_ablation",
    "smoothing_scan",
    "single_taps",
    "world",
    "write_calibration",
]

CALIBRATION_THRESHOLDS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 0.95, 0.99)


class Free(NamedTuple):
    """A free parameter: its name, its plausible range, whether it is searched on a log scale,
    why that range, and where it lives: ``fingertip`` (`FingertipParams`), ``histogram``
    (`HistogramLikelihood`) or ``start`` (`palpate.exploration.contour.START_SPREAD_MM`)."""

    name: str
    low: float
    high: float
    log: bool
    reason: str
    where: str = "fingertip"


FREE = (
    Free("noise_sd_counts", 0.27, 0.46, False,
         "white noise: the real iCub rest readings' within-trial s.d. (shared/data)"),
    Free("baseline_sd_counts", 0.33, 0.85, False,
         "per-tap drift of a rest level: the real readings' trial-to-trial s.d."),
    Free("depth_mm", 1.0, 2.0, False, "press beyond contact, on 2 mm of foam"),
    Free("depth_sd_mm", 0.005, 0.05, True, "z tapper repeatability (an NXT motor on a lever)"),
    Free("placement_sd_mm", 0.005, 0.03, True, "XY placement per tap: the RCX's ~20 um"),
    Free("foam_spread_mm", 0.4, 1.2, False, "lateral spread of pressure in 2 mm of foam"),
    Free("press_s", 0.1, 0.3, False, "ramp of the press within the 2 s tap"),
    Free("hold_s", 1.0, 1.2, False,
         "hold: the 2 s tap less its 0.2 s rest and two of the longest ramps (ends at rest)"),
    Free("session_rest_sd_counts", 0.33, 1.5, False,
         "rest level between collections: at least the real trial-to-trial spread"),
    Free("session_gain_sd", 0.001, 0.02, True,
         "a taxel's gain between collections (the same mounting, hours apart)"),
    Free("session_placement_sd_mm", 0.002, 0.03, True,
         "the object between collections: attached to the table, the robot's ~20 um"),
    Free("pseudo_count", 1e-10, 1e-1, True,
         "the histogram's Dirichlet concentration per bin (the paper gives none)", "histogram"),
    Free("start_spread_mm", 2.25, 9.0, False,
         "a run starts this far from the edge at most: the paper says only 'random'", "start"),
)  # fmt: skip


# Where the search starts: the result of earlier searches (the first from a point chosen by hand
# in the sharp, single-mounting corner of the ranges; the last before the objective read beta =
# 0.05 and 0.95 and asked its criteria with margins). A fixed start makes `calibrate` a
# deterministic function of its arguments, so its output is the defaults exactly.
INITIAL = {
    "noise_sd_counts": 0.33525324372015897,
    "baseline_sd_counts": 0.820371289215982,
    "depth_mm": 1.8777816845104098,
    "depth_sd_mm": 0.01379195155162924,
    "placement_sd_mm": 0.009066120418167133,
    "foam_spread_mm": 0.45528566986322405,
    "press_s": 0.16937019769102335,
    "hold_s": 1.1819021124392748,
    "session_rest_sd_counts": 0.39862594826146963,
    "session_gain_sd": 0.0015524365303371556,
    "session_placement_sd_mm": 0.009113872912816757,
    "pseudo_count": 1.0095022513127101e-10,
    "start_spread_mm": 5.4702830573078245,
}


def _split(values: dict) -> dict[str, dict]:
    where = {f.name: f.where for f in FREE}
    unknown = set(values) - set(where)
    if unknown:
        raise ValueError(f"unknown free parameters {sorted(unknown)}; known: {sorted(where)}")
    groups = {"fingertip": {}, "histogram": {}, "start": {}}
    for name, value in values.items():
        groups[where[name]][name] = value
    return groups


def defaults() -> dict:
    """The free parameters' values now in force (the committed defaults)."""
    owners = {"fingertip": FingertipParams(), "histogram": HistogramLikelihood()}
    return {f.name: float(START_SPREAD_MM if f.where == "start" else
                          getattr(owners[f.where], f.name)) for f in FREE}  # fmt: skip


def world(values: dict, seed: int = 0, histogram: dict | None = None):
    """The simulated world at ``values`` (free parameters; those of the fingertip and the
    histogram shape it, the others at their defaults): ``(likelihood, params, environment)``,
    the histogram fitted on a train session and the environment built from a test session, as
    `palpate reproduce` builds them. ``histogram``: `HistogramLikelihood`'s other arguments
    (``n_bins``, say), the defaults if None."""
    groups = _split(values)
    fingertip = FingertipParams()._replace(**groups["fingertip"])
    likelihood = HistogramLikelihood(**groups["histogram"], **(histogram or {}))
    train, test = (datasets.simulate(split, seed, params=fingertip) for split in datasets.SPLITS)
    return likelihood, likelihood.fit(train), DatasetEnvironment(test)


def measure(values: dict, *, runs: int = 10, decisions: int = 72, seed: int = 0,
            thresholds=CALIBRATION_THRESHOLDS, histogram: dict | None = None
            ) -> xr.Dataset:  # fmt: skip
    """Active perception in the world at ``values`` (and ``histogram``, as `world`): per
    threshold, the mean and standard error over runs of the angle and position errors and taps,
    and the fractions of decisions capped at ``max_taps`` (``capped``) and lost off the band
    (``lost``)."""
    likelihood, params, environment = world(values, seed, histogram)
    start = _split(values)["start"].get("start_spread_mm", START_SPREAD_MM)
    results = run_experiment(likelihood, params, environment, thresholds=thresholds,
                             n_runs=runs, n_decisions=decisions, key=jax.random.PRNGKey(seed),
                             start_spread_mm=start, progress=False).isel(strategy=0)  # fmt: skip
    per_run = results[["angle_error_deg", "position_error_mm", "taps"]].mean("decision")
    per_run["capped"] = (~results.decided).mean("decision")
    per_run["lost"] = results.lost.mean("decision")
    mean, se = per_run.mean("run"), per_run.std("run", ddof=1) / math.sqrt(runs)
    return xr.concat([mean, se], dim=xr.DataArray(["mean", "se"], dims="stat"))


def objective(curves: xr.Dataset, anchors=ANCHORS, max_capped: float = 0.05) -> float:
    """Distance of ``curves`` (from `measure`) to the anchors: the sum of squared log ratios,
    plus (100 x the excess)^2 wherever the fraction capped at beta <= 0.9, two standard errors
    up, is over ``max_capped``, plus (the rise in units of its standard error, beyond 1)^2
    where an error rises with beta. The margins are the issue's criteria read on a sample of
    runs: the bound must hold for a larger sample too, and a rise within one standard error is
    Monte Carlo noise."""
    mean, se = curves.sel(stat="mean"), curves.sel(stat="se")
    total = 0.0
    for a in anchors:
        value = float(mean[a.value].sel(threshold=a.threshold, method="nearest"))
        total += math.log((value + a.floor) / (a.paper + a.floor)) ** 2
    low = mean.threshold <= 0.9
    upper = mean.capped.sel(threshold=low).values + 2.0 * se.capped.sel(threshold=low).values
    total += float(((100.0 * np.maximum(upper - max_capped, 0.0)) ** 2).sum())
    for name in ("angle_error_deg", "position_error_mm"):
        total += float((np.maximum(rises(curves, name) - 1.0, 0.0) ** 2).sum())
    return total


def rises(curves: xr.Dataset, name: str) -> np.ndarray:
    """The change of the mean ``name`` from each threshold of ``curves`` (from `measure`) to the
    next, in units of its standard error (the two thresholds' combined): ``[n_thresholds - 1]``,
    positive where the error rises with beta."""
    mean, se = curves[name].sel(stat="mean").values, curves[name].sel(stat="se").values
    return np.diff(mean) / (np.hypot(se[1:], se[:-1]) + 1e-9)


class Calibration(NamedTuple):
    """What `calibrate` found.

    Attributes:
        values: the best free parameters.
        parameters: a row per free parameter: its range, where the search started, the value
            found (which the defaults are) and the reason for the range.
        anchors: a row per anchor: the paper's value, palpate's at ``values``, their ratio and
            whether it is within 30 %.
        curves: `measure` at ``values``.
        history: every evaluation, its values and objective.
    """

    values: dict
    parameters: pd.DataFrame
    anchors: pd.DataFrame
    curves: xr.Dataset
    history: pd.DataFrame


def _to_unit(values: dict, free=FREE) -> np.ndarray:
    """The inverse of `_from_unit`, clipped to the ranges."""
    u = [(math.log(values[f.name] / f.low) / math.log(f.high / f.low)) if f.log
         else (values[f.name] - f.low) / (f.high - f.low) for f in free]  # fmt: skip
    return np.clip(np.asarray(u, float), 0.0, 1.0)


def _from_unit(u, free=FREE) -> dict:
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    out = {}
    for x, f in zip(u, free, strict=True):
        if f.log:
            out[f.name] = float(math.exp(math.log(f.low) + x * math.log(f.high / f.low)))
        else:
            out[f.name] = float(f.low + x * (f.high - f.low))
    return out


def calibrate(*, n_design: int = 16, n_polish: int = 32, runs: int = 30, decisions: int = 72,
              seed: int = 0, free=FREE, progress: bool = True) -> Calibration:  # fmt: skip
    """Search the free parameters' ranges for the world closest to the anchors.

    Args:
        n_design: points of the scrambled Sobol design (seeded with ``seed``), after
            `INITIAL`.
        n_polish: evaluations of Nelder-Mead from the design's best point.
        runs, decisions: the Monte Carlo size of every evaluation (common random numbers).
    """
    if runs < 2 or decisions < 1 or n_design < 1 or n_polish < 0:
        raise ValueError(
            f"calibrate needs runs >= 2 (a standard error), decisions >= 1, n_design >= 1 and "
            f"n_polish >= 0; got {runs}, {decisions}, {n_design} and {n_polish}"
        )
    rows, best, seen = [], {"objective": math.inf}, {}
    bar = tqdm(total=1 + n_design + n_polish, desc="calibrating", unit="world",
               disable=not progress)  # fmt: skip

    def evaluate(u):
        bar.update()
        values = _from_unit(u, free)
        point = tuple(values.values())
        if point in seen:  # Nelder-Mead starts at the design's best, already measured
            return seen[point]
        curves = measure(values, runs=runs, decisions=decisions, seed=seed)
        loss = seen[point] = objective(curves)
        if loss < best["objective"]:  # a world is costly: keep the best's curves
            best.update(objective=loss, values=values, curves=curves)
        rows.append({**values, "objective": loss})
        return loss

    sobol = stats.qmc.Sobol(len(free), scramble=True, seed=seed).random(n_design)
    design = np.vstack([_to_unit(INITIAL, free), sobol])
    losses = [evaluate(u) for u in design]
    start = design[int(np.argmin(losses))]
    optimize.minimize(
        evaluate,
        start,
        method="Nelder-Mead",
        bounds=[(0.0, 1.0)] * len(free),
        options={"maxfev": n_polish, "initial_simplex": _simplex(start)},
    )
    bar.close()
    values, curves = best["values"], best["curves"]
    parameters = pd.DataFrame(
        [{"parameter": f.name, "low": f.low, "high": f.high, "start": INITIAL[f.name],
          "calibrated": values[f.name], "reason": f.reason} for f in free]
    )  # fmt: skip
    return Calibration(values, parameters, anchor_table(curves), curves, pd.DataFrame(rows))


def _simplex(start, size: float = 0.15) -> np.ndarray:
    """A simplex of ``size`` in the unit cube about ``start``, stepping inward at the faces."""
    steps = np.where(start + size <= 1.0, size, -size)
    return np.vstack([start, start + np.diag(steps)])


def anchor_table(curves: xr.Dataset, anchors=ANCHORS) -> pd.DataFrame:
    """Each anchor beside palpate's value: ratio, Monte Carlo standard error, within 30 %."""
    rows = []
    for a in anchors:
        sel = curves[a.value].sel(threshold=a.threshold, method="nearest")
        value, se = float(sel.sel(stat="mean")), float(sel.sel(stat="se"))
        rows.append({"threshold": a.threshold, "value": a.value, "paper": a.paper,
                     "palpate": value, "se": se, "ratio": value / a.paper,
                     "within_30pc": abs(value / a.paper - 1.0) <= 0.3})  # fmt: skip
    return pd.DataFrame(rows)


def single_taps(values: dict, seed: int = 0) -> pd.DataFrame:
    """What one tap says about the position in the world at ``values``: every tap of the test
    session, from a flat prior, a row per true position class (0: deepest over the object).

    Columns: ``bins`` (the bins a class's training histogram fills, mean over angles and
    taxels); the mean errors in mm of Eq. 9's MAP (the position marginal's, which the sensor
    moves by) and of the MAP class's position; ``deepest_share``, how often Eq. 9's MAP is one
    of the two classes deepest over the object."""
    likelihood, params, environment = world(values, seed)
    classes = ClassSpace()
    table = environment.log_likelihood_table(likelihood, params)  # [orientation, step, class]
    posterior, _ = update(classes.log_prior(), table)  # from a flat prior
    _, marginal = map_estimate(posterior, classes)  # [orientation, step]
    marginal = np.asarray(marginal)
    joint = np.asarray(posterior.argmax(-1)) % classes.n_positions  # angle-major classes
    true = np.arange(table.shape[1]) // classes.steps_per_position  # [step]
    # the counts back from the posterior predictive (HistogramLikelihood.fit)
    pseudo = likelihood.pseudo_count
    total = classes.steps_per_position * N_SAMPLES + likelihood.n_bins * pseudo
    filled = (np.exp(np.asarray(params.log_probs, float)) * total - pseudo > 0.5).sum(-1)
    step_mm, n_positions = classes.position_step_mm, classes.n_positions
    return pd.DataFrame({
        "position_class": np.arange(n_positions),
        "bins": filled.mean((0, 2)),
        "marginal_error_mm": [step_mm * np.abs(marginal[:, true == k] - k).mean()
                              for k in range(n_positions)],
        "joint_error_mm": [step_mm * np.abs(joint[:, true == k] - k).mean()
                           for k in range(n_positions)],
        "deepest_share": [(marginal[:, true == k] < 2).mean() for k in range(n_positions)],
    })  # fmt: skip


SESSION_SPREADS = ("session_rest_sd_counts", "session_gain_sd", "session_placement_sd_mm")


def _measure_unless(measured: xr.Dataset | None, values: dict, **monte_carlo) -> xr.Dataset:
    """``measured``, the world's curves already at hand, else `measure` of ``values``."""
    return measure(values, **monte_carlo) if measured is None else measured


def session_ablation(values: dict, *, runs: int = 10, decisions: int = 72, seed: int = 0,
                     measured: xr.Dataset | None = None) -> pd.DataFrame:  # fmt: skip
    """What the differences between two collections cost: active perception at ``values``
    (``measured``: its `measure`, if already at hand, as `Calibration.curves` is), then with
    each session spread set to zero in turn, then with none (train and test the same fingertip,
    only their noise differs). A row each, the means at every threshold."""
    cases = {"calibrated": values}
    cases |= {f"without {name}": values | {name: 0.0} for name in SESSION_SPREADS}
    cases["one session"] = values | dict.fromkeys(SESSION_SPREADS, 0.0)
    rows = []
    for case, v in cases.items():
        curves = _measure_unless(measured if case == "calibrated" else None, v, runs=runs,
                                 decisions=decisions, seed=seed)  # fmt: skip
        mean = curves.sel(stat="mean")
        for threshold in mean.threshold.values:
            m = mean.sel(threshold=threshold)
            rows.append({"world": case, "threshold": float(threshold),
                         **{k: float(m[k]) for k in ("angle_error_deg", "position_error_mm",
                                                     "taps", "capped", "lost")}})  # fmt: skip
    return pd.DataFrame(rows)


def fixed_pose(values: dict, *, repeats: int = 20, max_taps: int = 50, seed: int = 0,
               thresholds=CALIBRATION_THRESHOLDS) -> pd.DataFrame:  # fmt: skip
    """Whether more taps at one pose help, in the world at ``values``: for every orientation,
    ``repeats`` sequences of ``max_taps`` taps with the edge under the sensor's centre (the
    middle step of the class active perception moves it to), drawn as `DatasetEnvironment`
    draws them from the test session, from a flat prior and without moves; every threshold
    decides on the same sequences (`palpate.inference.decide`). A row per threshold: the mean
    angle error of all decisions, of those decided and of those capped at ``max_taps``; the
    fraction capped; how many decisions end on another angle class than at the threshold before,
    and how many of them are worse and better for it (paired, the same taps)."""
    likelihood, params, environment = world(values, seed)
    classes = environment.classes
    u_fix = int(classes.position_class_of(classes.edge_mm))
    step = u_fix * classes.steps_per_position + classes.steps_per_position // 2
    offset = float(classes.displacements_mm[step] - classes.edge_mm)
    observe = environment.observer(likelihood, params)
    angles = np.repeat(np.arange(classes.n_angles), repeats)  # [episode]
    keys = jax.random.split(jax.random.PRNGKey(seed), (len(angles), max_taps))
    draw = jax.vmap(jax.vmap(observe, (0, None, None)), (0, 0, None))
    liks = draw(keys, jnp.asarray(angles * classes.angle_step_deg, jnp.float32), offset)
    decision = decide(classes.log_prior(), liks, np.asarray(thresholds), classes=classes)
    chosen, decided = np.asarray(decision.angle_class), np.asarray(decision.decided)
    error, _ = classes.class_errors(chosen, 0, angles, 0)  # [threshold, episode]
    changed = np.vstack([np.zeros_like(chosen[:1], bool), chosen[1:] != chosen[:-1]])
    before = np.vstack([error[:1], error[:-1]])
    return pd.DataFrame({
        "threshold": np.asarray(thresholds, float),
        "angle_error_deg": error.mean(1),
        "decided_error_deg": _mean_where(error, decided),
        "capped_error_deg": _mean_where(error, ~decided),
        "capped": 1.0 - decided.mean(1),
        "changed": changed.mean(1),
        "worse": (changed & (error > before)).mean(1),
        "better": (changed & (error < before)).mean(1),
    })  # fmt: skip


def _mean_where(x, mask):
    """The mean of ``x [rows, n]`` over ``mask``'s entries in each row; NaN where it has none."""
    n = mask.sum(1)
    return np.where(n > 0, (x * mask).sum(1) / np.maximum(n, 1), np.nan)


# the histogram's smoothings `smoothing_scan` measures: pseudo-counts a decade or two apart over
# their range, and half and twice the paper's 100 bins
SMOOTHING, BINS = (1e-9, 1e-8, 1e-7, 1e-6, 1e-4, 1e-2), (50, 200)


def smoothing_scan(values: dict, *, pseudo_counts=SMOOTHING, bins=BINS, runs: int = 10,
                   decisions: int = 72, seed: int = 0, measured: xr.Dataset | None = None
                   ) -> pd.DataFrame:  # fmt: skip
    """The issue's criteria along the histogram's smoothing: active perception at ``values``
    with the pseudo-count at each of ``pseudo_counts`` and at ``values``' own (``measured``: its
    `measure`, if already at hand), then at ``values``' own with each number of ``bins``. A row
    each: the fraction of decisions capped at beta = 0.9 and that two standard errors up (as
    `objective` asks it); the rise of each error from the lowest threshold to the next, and the
    largest rise from beta = 0.9 up, in standard errors (`rises`; below zero where the error
    falls); the errors and taps at the highest threshold; the objective."""
    own, n_bins = values["pseudo_count"], HistogramLikelihood().n_bins
    cases = [(p, n_bins) for p in sorted({*pseudo_counts, own})]
    cases += [(own, b) for b in bins if b != n_bins]
    rows = []
    for pseudo_count, n in cases:
        calibrated = pseudo_count == own and n == n_bins
        curves = _measure_unless(measured if calibrated else None,
                                 values | {"pseudo_count": pseudo_count}, runs=runs,
                                 decisions=decisions, seed=seed,
                                 histogram=None if n == n_bins else {"n_bins": n})  # fmt: skip
        mean, se = curves.sel(stat="mean"), curves.sel(stat="se")
        high = mean.threshold.values[:-1] >= 0.9  # the pairs from beta = 0.9 up
        capped, capped_se = (c.capped.sel(threshold=0.9, method="nearest") for c in (mean, se))
        row = {"pseudo_count": pseudo_count, "n_bins": n, "calibrated": calibrated,
               "capped_0.9": float(capped),
               "capped_0.9_2se_up": float(capped + 2 * capped_se)}  # fmt: skip
        for name, short in (("angle_error_deg", "angle"), ("position_error_mm", "position")):
            z = rises(curves, name)
            row[f"{short}_rise_lowest_se"] = float(z[0])
            row[f"{short}_rise_from_0.9_se"] = float(z[high].max()) if high.any() else np.nan
        last = mean.isel(threshold=-1)
        row |= {f"{k}_at_top": float(last[k]) for k in ("angle_error_deg", "position_error_mm",
                                                        "taps")}  # fmt: skip
        rows.append(row | {"objective": objective(curves)})
    return pd.DataFrame(rows)


def write_calibration(found: Calibration, out, *, runs: int = 30, decisions: int = 72,
                      seed: int = 0, command: str | None = None) -> Path:  # fmt: skip
    """Write what `calibrate` found to ``out``: the tables (``parameters.csv``, ``anchors.csv``,
    ``history.csv``), the session ablation at the same Monte Carlo size (``sessions.csv``,
    `session_ablation`), what one tap says about the position (``single_taps.csv``,
    `single_taps`), the criteria along the histogram's smoothing (``smoothing.csv``,
    `smoothing_scan`), whether more taps at one pose help (``fixed_pose.csv``, `fixed_pose`),
    Figure ``calibration.png`` and ``index.md``. Returns its path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in ("parameters", "anchors", "history"):
        getattr(found, name).to_csv(out / f"{name}.csv", index=False)
    ablation = session_ablation(found.values, runs=runs, decisions=decisions, seed=seed,
                                measured=found.curves)  # fmt: skip
    ablation.to_csv(out / "sessions.csv", index=False)
    taps = single_taps(found.values, seed=seed)
    taps.to_csv(out / "single_taps.csv", index=False)
    smoothing = smoothing_scan(found.values, runs=runs, decisions=decisions, seed=seed,
                               measured=found.curves)  # fmt: skip
    smoothing.to_csv(out / "smoothing.csv", index=False)
    pose = fixed_pose(found.values, seed=seed)
    pose.to_csv(out / "fixed_pose.csv", index=False)
    plot_calibration(found.curves, ANCHORS).savefig(out / "calibration.png", dpi=110)
    missed = "; ".join(f"{a.value} at beta = {a.threshold:g}, {a.ratio:.2f} times the paper's"
                       for a in found.anchors.itertuples() if not a.within_30pc)  # fmt: skip
    if missed:
        missed = (f"Not within 30 %: {missed}. What is known of why: docs/method.md, "
                  "\"Calibration of the simulated world\".\n\n")  # fmt: skip
    index = out / "index.md"
    index.write_text(
        f"# Calibration\n\n`{command or 'palpate calibrate'}`: {len(found.history)} worlds, "
        f"{runs} runs of {decisions} decisions each, common random numbers (seed {seed}).\n\n"
        f"## Free parameters\n\n{markdown_table(found.parameters, index=False)}\n\n"
        f"## The paper's Figure 5 anchors\n\n{markdown_table(found.anchors, index=False)}\n\n"
        f"{missed}![calibration](calibration.png)\n\n"
        "## What the differences between sessions cost\n\n"
        "Active perception at the calibrated values, with each session spread set to zero in "
        "turn, and with train and test from one session:\n\n"
        f"{markdown_table(ablation.round(3), index=False)}\n\n"
        "## What one tap says about the position\n\nEvery tap of the test session from a flat "
        "prior, by its true position class (0: deepest over the object): the bins a class's "
        "histogram fills, the mean errors of Eq. 9's MAP (the position marginal's, which moves "
        "the sensor) and of the MAP class's position, and how often Eq. 9's MAP is one of the "
        "two deepest classes:\n\n"
        f"{markdown_table(taps.round(3), index=False)}\n\n"
        "## The criteria along the histogram's smoothing\n\nActive perception at the calibrated "
        "values with the pseudo-count at each value, then with half and twice the bins: the "
        "fraction of decisions capped at beta = "
        "0.9 (and two standard errors up, as the objective asks it); each error's rise from beta "
        "= 0 to the next threshold, and its largest rise from beta = 0.9 up, in standard errors "
        "(below zero: it falls); the errors and taps at beta = 0.99; the objective:\n\n"
        f"{markdown_table(smoothing, index=False)}\n\n"
        "## Whether more taps at one pose help\n\nFor every orientation, 20 sequences of 50 "
        "taps with the edge under the sensor's centre, drawn from the test session as the "
        "environment draws them (among the three recorded taps nearest the pose), from a flat "
        "prior, without moves; every threshold decides on the same taps. The angle errors of "
        "all decisions, of those decided and of those capped at 50 taps; the fraction capped; "
        "the decisions that end on another angle class than at the threshold before, and those "
        "of them worse and better for it:\n\n"
        f"{markdown_table(pose.round(3), index=False)}\n"
    )  # fmt: skip
    return index
