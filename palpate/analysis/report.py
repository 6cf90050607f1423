"""The report of an experiment: figures, the paper's tables, the tests it lacks, the Bayesian
comparison and a manifest, under one directory with an ``index.md`` that links them all."""

from __future__ import annotations

import json
import platform
import subprocess
import time
from importlib import metadata
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import pandas as pd
import xarray as xr

from palpate.analysis import bayes, statistics
from palpate.analysis.figures import adaptive_strategies, plot_adaptation, plot_errors, plot_paths
from palpate.analysis.paper import lost_summary, next_to_paper
from palpate.analysis.tradeoff import excess_error, taps_to_reach

__all__ = ["markdown_table", "write_report"]

PACKAGES = ("palpate", "jax", "numpyro", "funsor", "arviz", "statsmodels", "scipy", "xarray",
            "numpy", "pandas", "matplotlib")  # fmt: skip
LABELS = {"angle_error_deg": "angle error (deg)", "position_error_mm": "position error (mm)"}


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


class _Writer:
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
                 progress: bool = False) -> Path:  # fmt: skip
    """Write the report of ``results`` (from `palpate.exploration.run_experiment`) to ``out``.

    Args:
        contour: the object followed, for Figure 6 (None: the figure is left out).
        likelihoods: a `palpate.analysis.likelihoods.compare_likelihoods` table, if any.
        key: PRNG key of the Bayesian fits (default ``PRNGKey(0)``).
        timings: seconds spent on each stage before the report, for the manifest.
        command: the command that made the results, for the manifest.

    Returns:
        the path of ``index.md``.
    """
    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    w = _Writer(out)
    names = [str(s) for s in results.strategy.values]
    runs = statistics.tidy_errors(results)  # the unit: a run's mean error at a threshold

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
    w.table("lost", "Decisions lost off the band, and errors over all decisions (the paper's) "
            "and over those on the band", lost_summary(results),
            note="A decision is lost when the sensor's last tap was off the explored band "
            "(more than 9 mm from the edge either way: `ClassSpace.off_band`).\n\n",
            index=False)  # fmt: skip

    w.text("## The paper's statistics\n\nThe unit of observation is a run's mean error at one "
           f"threshold, pooled over thresholds as the paper pools: {len(runs)} observations, "
           f"{runs.groupby('strategy').size().iloc[0]} per strategy.\n")  # fmt: skip
    w.table("table1", "Table 1: errors by strategy", statistics.describe(runs))
    enough = results.sizes["run"] >= 2  # standard errors need two runs
    if len(names) > 1 and not enough:
        w.text("One run is too few for the statistics: run at least two.\n")
    elif len(names) > 1:
        pairwise = statistics.pairwise_anova(runs)
        for number, (pair, rows) in enumerate(pairwise.groupby("pair", sort=False), 2):
            w.table(f"table{number}", f"Table {number}: one-way ANOVA, {pair}",
                    rows.drop(columns="pair"), index=False)  # fmt: skip
        _extra_tests(w, runs)
        _bayesian(w, runs, key, progress)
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
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2, default=str))
    header = (f"# Report: {', '.join(names)}\n\n{results.sizes['run']} runs x "
              f"{results.sizes['decision']} decisions at {results.sizes['threshold']} thresholds;"
              f" likelihood {results.attrs.get('likelihood', '?')}, environment "
              f"{results.attrs.get('environment', '?')}. Configuration, versions, seeds and "
              "timings: [manifest.json](manifest.json).\n")  # fmt: skip
    index = out / "index.md"
    index.write_text("\n".join([header, *w.sections]))
    return index


def _seed(key):
    return 0 if key is None else [int(x) for x in jax.random.key_data(key).ravel()]


def _extra_tests(w: _Writer, runs: pd.DataFrame) -> None:
    w.text("## What the paper's ANOVA lacks\n\nThe errors are skewed and their variances "
           "differ between strategies; these tests do not assume otherwise.\n")  # fmt: skip
    rows = []
    for value in statistics.ERRORS:
        welch = statistics.welch_anova(runs, value)
        h, p = statistics.kruskal(runs, value)
        eta2, low, high = statistics.eta_squared(runs, value)
        rows.append({"value": value, "welch_f": welch.f, "welch_df": f"{welch.df_between:g}, "
                     f"{welch.df_within:.1f}", "welch_p": welch.p, "kruskal_h": h,
                     "kruskal_p": p, "eta_squared": eta2, "eta_squared_95ci": f"{low:.3g}-"
                     f"{high:.3g}"})  # fmt: skip
    w.table("omnibus", "Welch's ANOVA, Kruskal-Wallis and eta squared (bootstrap 95 % interval)",
            pd.DataFrame(rows), index=False)  # fmt: skip
    for value in statistics.ERRORS:
        label = LABELS[value]
        w.table(f"tukey_{value}", f"Tukey HSD, {label}", statistics.tukey_hsd(runs, value),
                index=False)  # fmt: skip
        w.table(f"games_howell_{value}", f"Games-Howell, {label}",
                statistics.games_howell(runs, value), index=False)  # fmt: skip
        w.table(f"cohens_d_{value}", f"Cohen's d (95 % interval), {label}",
                statistics.cohens_d(runs, value), index=False)  # fmt: skip


def _bayesian(w: _Writer, runs: pd.DataFrame, key, progress: bool) -> None:
    az = bayes.import_arviz()
    w.text("## Bayesian comparison\n\nA hurdle log-normal model of run-mean errors by strategy "
           "(`palpate.analysis.bayes`), NUTS; differences are of the strategies' mean errors, "
           "the second minus the first, with 94 % HDIs, the region of practical equivalence "
           "(ROPE) and the probability that the first strategy's error is smaller.\n")  # fmt: skip
    fits = {value: bayes.compare_groups(runs, value, key=key, progress=progress)
            for value in statistics.ERRORS}  # fmt: skip
    for value, fit in fits.items():
        status = ("All chains converged (r_hat < 1.01, ESS >= 400)." if fit.converged else
                  "**Convergence check failed**: do not trust these numbers; see the "
                  f"diagnostics in [bayes_diagnostics_{value}.csv](bayes_diagnostics_{value}.csv)"
                  ".")  # fmt: skip
        w.table(f"bayes_{value}", f"Posterior differences, {LABELS[value]}", fit.differences,
                note=f"{status}\n\n", index=False)  # fmt: skip
        fit.diagnostics.to_csv(w.out / f"bayes_diagnostics_{value}.csv")
        w.files.append(f"bayes_diagnostics_{value}.csv")
    fig, axes = plt.subplots(1, len(fits), figsize=(11, 3.2), constrained_layout=True)
    for ax, (value, fit) in zip(axes, fits.items(), strict=True):
        az.plot_forest(fit.idata, var_names=["difference"], hdi_prob=0.94, combined=True,
                       textsize=8, ax=ax)  # fmt: skip
        rope = fit.differences.rope.iloc[0]
        ax.axvspan(-rope, rope, color="0.85", zorder=0)
        ax.axvline(0, color="0.4", lw=0.8)
        ax.set_title(LABELS[value], fontsize=9)
    fig.suptitle("Differences of mean errors: posterior mean and 94 % HDI, ROPE shaded",
                 fontsize=10)  # fmt: skip
    w.figure("forest.png", "Forest plot of the Bayesian differences", fig)
