"""The report of an experiment: figures, the paper's tables and tests, comparisons paired by
run, the Bayesian comparison and a manifest, under one directory with an ``index.md`` that
links them all."""

from __future__ import annotations

import itertools
import json
import platform
import subprocess
import time
from importlib import metadata
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import xarray as xr

from palpate.analysis import bayes, statistics
from palpate.analysis.figures import (
    adaptive_strategies,
    plot_adaptation,
    plot_errors,
    plot_paths,
    plot_ppc,
)
from palpate.analysis.paper import lost_summary, next_to_paper
from palpate.analysis.shifts import shift_summary
from palpate.analysis.tradeoff import excess_error, taps_to_reach

__all__ = ["BAYES_RUNS", "ReportWriter", "check_bayes_runs", "markdown_table", "write_report"]

PACKAGES = ("palpate", "jax", "numpyro", "funsor", "arviz", "statsmodels", "scipy", "xarray",
            "numpy", "pandas", "matplotlib")  # fmt: skip
LABELS = {"angle_error_deg": "angle error (deg)", "position_error_mm": "position error (mm)"}
BAYES_RUNS = 100


def check_bayes_runs(bayes_runs: int | None) -> None:
    """ValueError unless ``bayes_runs`` (`write_report`'s) is None or >= 0."""
    if bayes_runs is not None and bayes_runs < 0:
        raise ValueError(f"bayes_runs must be >= 0 (0: no Bayesian comparison), got {bayes_runs}")


def _commit() -> str:
    """The commit of the package's checkout, marked where its code differs from it."""
    here = Path(__file__).parent

    def git(*args):
        return subprocess.run(["git", *args], capture_output=True, text=True, cwd=here,
                              timeout=10, check=True).stdout.strip()  # fmt: skip

    try:
        changed = git("status", "--porcelain", "--", str(here.parent))
        return git("rev-parse", "HEAD") + (" with uncommitted changes" if changed else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _versions() -> dict:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def _cell(x) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x).replace("|", "\\|")


def markdown_table(frame: pd.DataFrame, index: bool = True) -> str:
    """``frame`` as a GitHub Markdown table (multi-level labels joined by spaces)."""
    frame = frame.reset_index() if index else frame
    labels = [" ".join(map(str, c)) if isinstance(c, tuple) else str(c) for c in frame.columns]
    lines = ["| " + " | ".join(labels) + " |", "|" + " --- |" * len(labels)]
    lines += ["| " + " | ".join(_cell(x) for x in row) + " |" for row in frame.itertuples(False)]
    return "\n".join(lines)


class ReportWriter:
    """Collects the report's files and the index's sections."""

    def __init__(self, out: Path):
        self.out, self.sections, self.files = out, [], []

    def table(self, stem: str, title: str, frame: pd.DataFrame, note: str = "",
              index: bool = True) -> None:  # fmt: skip
        frame.to_csv(self.out / f"{stem}.csv", index=index)
        body = markdown_table(frame, index)
        (self.out / f"{stem}.md").write_text(body + "\n")
        self.files += [f"{stem}.csv", f"{stem}.md"]
        self.sections.append(f"### {title}\n\n{note}{body}\n\n[CSV]({stem}.csv)\n")

    def figure(self, name: str, title: str, fig) -> None:
        fig.savefig(self.out / name, dpi=110)
        plt.close(fig)  # a long session writes many reports
        self.files.append(name)
        self.sections.append(f"### {title}\n\n![{title}]({name})\n")

    def text(self, markdown: str) -> None:
        self.sections.append(markdown)


def write_report(results: xr.Dataset, out, *, contour=None, likelihoods: pd.DataFrame | None = None,
                 key=None, timings: dict | None = None, command: str | None = None,
                 bayes_runs: int | None = BAYES_RUNS, progress: bool = False) -> Path:  # fmt: skip
    """Write the report of ``results`` (from `palpate.exploration.run_experiment`) to ``out``.

    Args:
        contour: the object followed, for Figure 6 (None: the figure is left out).
        likelihoods: a `palpate.analysis.likelihoods.compare_likelihoods` table, if any.
        key: PRNG key of the Bayesian fits (default ``PRNGKey(0)``).
        timings: seconds spent on each stage before the report, for the manifest.
        command: the command that made the results, for the manifest.
        bayes_runs: the Bayesian comparison reads the first this many runs (None: all; 0:
            none); its cost grows with them, and 100 decide most thresholds.

    Returns:
        the path of ``index.md``.
    """
    check_bayes_runs(bayes_runs)
    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    w = ReportWriter(out)
    names = [str(s) for s in results.strategy.values]
    w.text("## Figures\n")
    w.figure("fig5_errors.png", "Figure 5: errors against threshold and reaction time",
             plot_errors(results))  # fmt: skip
    if contour is not None:
        w.figure("fig6_paths.png", "Figure 6: contour following paths",
                 plot_paths(results, contour))  # fmt: skip
    for number, name in ((7, "weighted_prior"), (8, "weighted_posterior")):
        if name in names and "active" in names:
            w.figure(f"fig{number}_{name}.png", f"Figure {number}: {name} against active",
                     plot_errors(results, ["active", name],
                                 title=f"{name} against active perception"))  # fmt: skip
    if adaptive_strategies(results):
        w.figure("fig9_adaptation.png", "Figure 9: forward-model accuracy and confidence",
                 plot_adaptation(results))  # fmt: skip

    w.text("## Next to the paper\n")
    w.table("paper", "The paper's Figures 5, 7 and 8 beside palpate's (mean over runs and "
            "decisions)", next_to_paper(results), index=False)  # fmt: skip
    w.table("lost", "Decisions lost off the band or capped, and errors over all decisions (the "
            "paper's), over those on the band and over those that crossed the threshold",
            lost_summary(results),
            note="A decision is lost when the sensor's last tap was off the explored band "
            "(more than 9 mm from the edge either way: `ClassSpace.off_band`), capped when it "
            "reached `max_taps` below the threshold.\n\n", index=False)  # fmt: skip
    if results.sizes["decision"] >= 3:
        w.table("shifts", "Angle shifts between consecutive decisions, perception's bias at each "
                "orientation, and the forward model's Delta", shift_summary(results),
                note="Shifts in angle classes, over every run's consecutive decisions "
                "(`palpate.analysis.shifts.shift_summary`; docs/method.md, \"What Delta "
                "learns\").\n\n", index=False)  # fmt: skip

    enough = results.sizes["run"] >= 3  # a paired comparison needs three runs
    if len(names) > 1 and not enough:
        w.text("## Statistics\n\nFewer than three runs are too few for the statistics.\n")
    elif len(names) > 1:
        _paper_tables(w, results)
        _paired(w, results)
        if bayes_runs == 0:
            w.text("## Bayesian comparison\n\nLeft out (`bayes_runs=0`).\n")
        else:
            _bayesian(w, results, key, progress, bayes_runs)
    if "active" in names and len(names) > 1 and enough:
        w.text("## Accuracy against reaction time\n")
        w.table("taps_to_reach", "Taps each strategy needs to reach active perception's best "
                "angle error", taps_to_reach(results))  # fmt: skip
        w.table("excess_error", "Angle error above active perception's, against 3 standard "
                "errors over runs", excess_error(results))  # fmt: skip
    if likelihoods is not None:
        w.text("## Likelihoods\n")
        w.table("likelihoods", "Held-out log-likelihood (nats per count) and one-tap errors",
                likelihoods)  # fmt: skip

    configuration = dict(results.attrs)
    configuration.update(
        strategies=names, thresholds=[float(t) for t in results.threshold.values],
        runs=int(results.sizes["run"]), decisions=int(results.sizes["decision"]),
    )  # fmt: skip
    manifest = {
        "commit": _commit(),
        "command": command,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": _versions(),
        "seeds": {"experiment": results.attrs.get("seed"), "bayes": _seed(key)},
        "configuration": configuration,
        "timings_s": dict(timings or {}) | {"report": round(time.perf_counter() - start, 1)},
        "files": w.files,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2, default=_plain))
    header = (f"# Report: {', '.join(names)}\n\n{results.sizes['run']} runs x "
              f"{results.sizes['decision']} decisions at {results.sizes['threshold']} thresholds;"
              f" likelihood {results.attrs.get('likelihood', '?')}, environment "
              f"{results.attrs.get('environment', '?')}. Configuration, versions, seeds and "
              "timings: [manifest.json](manifest.json).\n")  # fmt: skip
    index = out / "index.md"
    index.write_text("\n".join([header, *w.sections]))
    return index


def _plain(x):
    """A value JSON lacks as one it has: a number read from a file (a NumPy scalar) as the
    number, anything else as its text."""
    return x.item() if isinstance(x, np.generic) else str(x)


def _seed(key):
    return 0 if key is None else [int(x) for x in jax.random.key_data(key).ravel()]


def _paper_tables(w: ReportWriter, results: xr.Dataset) -> None:
    runs = min(statistics.PAPER_RUNS_PER_THRESHOLD, results.sizes["run"])
    frame = statistics.paper_observations(results, runs)
    per = len(frame) // frame.strategy.nunique()
    w.text("## The paper's Tables 1-4, as the paper computed them\n\nThe paper's unit, inferred "
           "from its own tables (docs/method.md, \"Statistics\"): a run's mean error in classes "
           f"(angle classes of 5 deg, position classes of 1 mm), {runs} runs at each of "
           f"{results.sizes['threshold']} thresholds pooled: {per} per strategy (the paper's: "
           "about 150, 144-165). These tables stand beside the paper's; what holds is in the "
           "paired and Bayesian comparisons below.\n")  # fmt: skip
    w.table("table1", "Table 1: errors by strategy, in classes",
            statistics.describe(frame, statistics.PAPER_VALUES))  # fmt: skip
    pairwise = statistics.pairwise_anova(frame, statistics.PAPER_VALUES)
    for number, (pair, rows) in enumerate(pairwise.groupby("pair", sort=False), 2):
        w.table(f"table{number}", f"Table {number}: one-way ANOVA, {pair}",
                rows.drop(columns="pair"), index=False)  # fmt: skip


def _paired(w: ReportWriter, results: xr.Dataset) -> None:
    names = [str(s) for s in results.strategy.values]
    w.text("## Comparisons paired by run\n\nRun *i* uses the same key for every strategy and "
           "threshold (`run_key`): the same start and the same noise. So each threshold's "
           "difference of two strategies is measured within runs: the mean of the paired "
           "differences of run means (first minus second), a BCa bootstrap 95 % interval, the "
           "paired t-test's p where the differences pass Shapiro-Wilk at 0.05 and Wilcoxon's "
           "signed-rank p where not (`test`; it is about the median difference, also given), "
           "and Holm's adjustment over thresholds.\n")  # fmt: skip
    for value in statistics.ERRORS:
        pairs = itertools.combinations(names, 2)
        table = pd.concat({f"{a} - {b}": statistics.paired_comparison(results, value, a, b)
                           for a, b in pairs}, names=["pair"])  # fmt: skip
        w.table(f"paired_{value}", f"Paired differences by threshold, {LABELS[value]}", table)
    rows = [statistics.blocked_anova(results, value).reset_index().assign(value=value)
            for value in statistics.ERRORS]  # fmt: skip
    w.table("blocked_anova", "Omnibus: strategy x threshold, run as a block (two-way "
            "repeated-measures ANOVA of run means; it assumes sphericity)",
            pd.concat(rows).set_index(["value", "effect"]))  # fmt: skip


def _bayesian(w: ReportWriter, results: xr.Dataset, key, progress: bool, bayes_runs) -> None:
    runs = results.sizes["run"] if bayes_runs is None else min(bayes_runs, results.sizes["run"])
    subset = results.isel(run=slice(runs))
    w.text("## Bayesian comparison\n\nA model of run means per threshold "
           "(`palpate.analysis.bayes`): a run effect shared by the strategies on a run, a "
           "component for runs that lose the contour (anywhere between no error and the "
           "largest), otherwise zero or Gamma; priors in the data's units. NUTS, 2 chains. "
           "Three candidates, compared by leave-one-run-out LOO; the differences are read off "
           f"the one LOO prefers, where its checks pass. The first {runs} runs.\n")  # fmt: skip
    fits = {value: bayes.compare_strategies(subset, value, key=key, progress=progress)
            for value in statistics.ERRORS}  # fmt: skip
    for value, fit in fits.items():
        loo = fit.loo[["rank", "elpd_loo", "p_loo", "elpd_diff", "se", "dse", "weight",
                       "warning"]].rename_axis("model")  # fmt: skip
        w.table(f"loo_{value}", f"LOO, {LABELS[value]}: chosen \"{fit.chosen}\"", loo,
                note=_loo_note(fit))  # fmt: skip
    w.figure("ppc.png", "Posterior predictive checks of the chosen models",
             plot_ppc({v: f.ppc for v, f in fits.items()}, LABELS))  # fmt: skip
    for value, fit in fits.items():
        divergences = int(fit.fits[fit.chosen].sample_stats.diverging.sum())
        converged = fit.diagnostics.converged
        note = (f"Checks of the chosen model: the posterior predictive check passes at "
                f"{int(fit.ppc.passes.sum())} of {len(fit.ppc)} strategy-thresholds, the "
                f"sampler converged (r_hat < 1.01, ESS >= 400) at {int(converged.sum())} of "
                f"{len(converged)}, with {divergences} divergences; diagnostics in "
                f"[bayes_diagnostics_{value}.csv](bayes_diagnostics_{value}.csv). A verdict "
                "is given only where both pass: the 94 % HDI of the difference (first minus "
                "second) outside the ROPE ('a lower' or 'b lower') or inside it "
                "('equivalent').\n\n")  # fmt: skip
        w.table(f"bayes_{value}", f"Posterior differences, {LABELS[value]}",
                fit.differences.set_index(["a", "b", "threshold"]), note=note)  # fmt: skip
        fit.diagnostics.to_csv(w.out / f"bayes_diagnostics_{value}.csv")
        fit.ppc.to_csv(w.out / f"ppc_{value}.csv")
        w.files += [f"bayes_diagnostics_{value}.csv", f"ppc_{value}.csv"]


def _loo_note(fit) -> str:
    loo = fit.loo
    runner = loo.iloc[1]
    first, second = (fit.pointwise[name] for name in (fit.chosen, loo.index[1]))
    good_k = first.good_k
    flagged = (first.pareto_k > good_k) | (second.pareto_k > good_k)  # [threshold, run]
    share = float((first.loo_i - second.loo_i).where(flagged, 0.0).sum())
    lead = (f'"{fit.chosen}" leads "{loo.index[1]}" by {runner.elpd_diff:.1f} nats (standard '
            f"error {runner.dse:.1f}). `warning` marks a Pareto k above {good_k:.2f} (ArviZ's "
            f"bound at {first.n_samples} draws) for some runs: their LOO terms are estimates "
            "of less certainty. ")  # fmt: skip
    if not flagged.any():
        return lead + "No run of these two candidates is so marked.\n\n"
    n = int(flagged.sum())
    return lead + (f"Of these two candidates' {flagged.size} runs, {n} "
                   f"{'is' if n == 1 else 'are'} so marked in either; they count {share:+.1f} "
                   f"nats towards the lead ({runner.elpd_diff - share:.1f} without "
                   "them).\n\n")  # fmt: skip
