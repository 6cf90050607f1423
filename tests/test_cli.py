import argparse
import importlib.util
import json
import re
import subprocess
import sys

import jax
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from palpate.analysis import bayes, calibration
from palpate.analysis.calibration import CALIBRATION_THRESHOLDS
from palpate.cli import build_parser, main
from palpate.io import datasets
from palpate.io.session import read_session
from tests.analysis.synthetic import calibration_curves


def test_dataset_simulate_writes_train_and_test(simulated_dir):
    train = datasets.load(simulated_dir / "train.nc")
    test = datasets.load(simulated_dir / "test.nc")
    for ds in (train, test):
        assert dict(ds["taps"].sizes) == {"orientation": 72, "step": 90, "sample": 100,
                                          "taxel": 12}  # fmt: skip
        assert ds["taps"].dtype == np.uint8
    assert (train["taps"].values != test["taps"].values).mean() > 0.3  # two collections
    assert train.attrs["split"] == "train" and test.attrs["split"] == "test"


def test_dataset_info(simulated_dir, capsys):
    assert main(["dataset", "info", str(simulated_dir / "test.nc")]) == 0
    out = capsys.readouterr().out
    assert "orientation=72, step=90, sample=100, taxel=12 (uint8)" in out
    assert "displacement_mm: 0..17.8" in out


def test_dataset_plot(simulated_dir, tmp_path, capsys):
    out = tmp_path / "fig" / "pressures.png"
    assert main(["dataset", "plot", str(simulated_dir / "train.nc"), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_errors_are_reported_not_raised(tmp_path, capsys):
    assert main(["dataset", "info", str(tmp_path / "absent.nc")]) == 2
    assert "no dataset" in capsys.readouterr().err
    assert main(["dataset", "plot", "x.nc", "--out", "y.png", "--orientations", "3"]) == 2
    from palpate.io import datasets

    taps = xr.Dataset({"taps": (("tap", "sample", "taxel"), np.zeros((2, 100, 12), np.uint8)),
                       "x_mm": ("tap", np.zeros(2)), "y_mm": ("tap", np.zeros(2)),
                       "decision": ("tap", np.zeros(2, int))})  # fmt: skip
    session = datasets.save(taps, tmp_path / "taps.nc")
    capsys.readouterr()
    assert main(["dataset", "plot", str(session), "--out", str(tmp_path / "p.png")]) == 2
    assert "not a collection along the band" in capsys.readouterr().err
    assert main(["dataset", "info", str(datasets.save(taps.isel(tap=slice(0, 0)),
                                                      tmp_path / "none.nc"))]) == 0  # fmt: skip
    assert "counts: none (no taps)" in capsys.readouterr().out


def test_likelihood_compare(simulated_dir, tmp_path, capsys):
    args = ["likelihood", "compare", "--train", str(simulated_dir / "train.nc"), "--test",
            str(simulated_dir / "test.nc"), "--likelihoods", "histogram", "gaussian-full",
            "--out", str(tmp_path), "--quiet"]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "histogram" in out and "gaussian-full" in out and "held_out_log_lik" in out
    table = pd.read_csv(tmp_path / "likelihoods.csv", index_col=0)
    assert list(table.index) == ["histogram", "gaussian-full"]
    assert (table["angle_error_deg"] < 90).all() and (table["position_error_mm"] < 9).all()


def linked_files(index):
    """The files an index.md links to (figures and tables)."""
    return sorted(set(re.findall(r"\]\(([^)]+)\)", index.read_text())))


def test_reproduce_writes_the_whole_report(default_pair, comparison, monkeypatch, tmp_path,
                                           capsys):  # fmt: skip
    # NUTS is fitted and checked in tests/analysis/test_bayes.py; here the report writes what
    # the comparison returns (that fit, for both errors), for the runs it was asked to read
    asked = []

    def compare(results, value, **kwargs):
        asked.append((value, results.sizes["run"]))
        return comparison[1]

    monkeypatch.setattr(bayes, "compare_strategies", compare)
    out = tmp_path / "report"
    args = ["reproduce", "--runs", "4", "--decisions", "5", "--thresholds", "0", "0.5", "0.99",
            "--bayes-runs", "3", "--compare-likelihoods", "histogram", "gaussian", "--out",
            str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    assert asked == [("angle_error_deg", 3), ("position_error_mm", 3)]
    results = xr.load_dataset(out / "results.nc", engine="h5netcdf")
    assert dict(results.taps.sizes) == {"strategy": 3, "threshold": 3, "run": 4, "decision": 5}
    assert list(results.strategy.values) == ["active", "weighted_prior", "weighted_posterior"]
    for name in ("angle_error_deg", "position_error_mm", "taps", "delta", "alpha",
                 "prediction_correct"):  # fmt: skip
        assert name in results
    assert results.alpha.sel(strategy="active").isnull().all()
    adaptive = results.alpha.sel(strategy="weighted_prior", decision=slice(2, None))
    assert ((adaptive >= 0) & (adaptive <= 1)).all()

    index = out / "index.md"
    links = linked_files(index)
    for figure in ("fig5_errors.png", "fig6_paths.png", "fig7_weighted_prior.png",
                   "fig8_weighted_posterior.png", "fig9_adaptation.png", "ppc.png"):  # fmt: skip
        assert figure in links and (out / figure).read_bytes()[:4] == b"\x89PNG"
    tables = ["table1", "table2", "table3", "table4", "paired_angle_error_deg", "blocked_anova",
              "likelihoods", "taps_to_reach", "loo_position_error_mm",
              "bayes_angle_error_deg", "shifts", "lost"]  # fmt: skip
    for table in tables:
        assert f"{table}.csv" in links and (out / f"{table}.md").stat().st_size > 0
    for link in links:
        assert (out / link).stat().st_size > 0, link
    text = index.read_text()
    assert "Table 2: one-way ANOVA, active vs weighted_prior" in text
    assert "Table 4: one-way ANOVA, weighted_prior vs weighted_posterior" in text
    assert "21 per strategy" not in text and "4 runs at each of 3 thresholds pooled: 12" in text
    assert "The first 3 runs." in text
    assert (results.run_key.dims, results.run_key.shape) == (("run", "key_word"), (4, 2))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["configuration"]["runs"] == 4 and manifest["seeds"]["experiment"] == 0
    assert {"experiment", "likelihoods", "report"} <= set(manifest["timings_s"])
    assert manifest["versions"]["numpyro"] and manifest["command"].startswith("palpate")
    assert list(pd.read_csv(out / "likelihoods.csv").likelihood) == ["histogram", "gaussian"]
    assert "angle_error_deg" in capsys.readouterr().out

    # palpate report rebuilds it from the saved results, likelihood table included (here
    # without the Bayesian comparison, which the first report tested)
    again = tmp_path / "again"
    assert main(["report", str(out / "results.nc"), "--out", str(again),
                 "--bayes-runs", "0"]) == 0  # fmt: skip
    bayesian = {link for link in links if link.startswith(("loo_", "bayes_", "ppc"))}
    assert linked_files(again / "index.md") == sorted(set(links) - bayesian)
    rebuilt, original = (pd.read_csv(d / "table2.csv") for d in (again, out))
    pd.testing.assert_frame_equal(rebuilt, original)


def test_report_refuses_what_is_not_results(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing.nc"), "--out", str(tmp_path)]) == 2
    assert "no results file" in capsys.readouterr().err
    xr.Dataset({"x": ("a", [1.0])}).to_netcdf(tmp_path / "other.nc", engine="h5netcdf")
    assert main(["report", str(tmp_path / "other.nc"), "--out", str(tmp_path)]) == 2
    assert "does not hold experiment results" in capsys.readouterr().err


def test_reproduce_takes_strategies_with_commas_the_adaptation_modes_a_prior_and_a_normal(
    default_pair, tmp_path
):
    out, prior = tmp_path / "report", tmp_path / "prior.npz"
    np.savez(prior, position_probs=np.full(18, 1 / 18))
    args = ["reproduce", "--runs", "1", "--decisions", "4", "--thresholds", "0.9",
            "--strategies", "active,weighted_posterior", "--forward", "paper", "--confidence",
            "dbn", "--prior", str(prior), "--reposition", "perceived", "--compare-likelihoods",
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    results = xr.load_dataset(out / "results.nc", engine="h5netcdf")
    assert list(results.strategy.values) == ["active", "weighted_posterior"]
    assert (results.attrs["forward"], results.attrs["confidence"]) == ("paper", "dbn")
    assert results.attrs["reposition"] == "perceived"
    assert results.attrs["prior"] == str(prior)
    assert not (out / "fig7_weighted_prior.png").exists()
    assert (out / "fig8_weighted_posterior.png").exists()
    assert not (out / "likelihoods.csv").exists()
    note = "Fewer than three runs are too few for the statistics"
    assert note in (out / "index.md").read_text()


def test_reproduce_refuses_bad_thresholds_and_strategies(default_pair, capsys):
    assert main(["reproduce", "--thresholds", "1.5", "--quiet", "--runs", "1"]) == 2
    assert "thresholds must be" in capsys.readouterr().err
    assert main(["reproduce", "--strategies", "active,greedy", "--quiet", "--runs", "1"]) == 2
    assert "unknown strategy 'greedy'" in capsys.readouterr().err
    assert main(["reproduce", "--prior", "absent.npz", "--quiet", "--runs", "1"]) == 2
    assert "no prior file at absent.npz" in capsys.readouterr().err
    for bad, says in [(["--strategies", ","], "strategies must be named once each"),
                      (["--strategies", "active,active"], "strategies must be named once each"),
                      (["--thresholds", "0.5", "0.5"], r"thresholds must differ, got \[0.5, 0.5\]"),
                      (["--seed", "99999999999999999999999"], r"seed must be in \[0, 2\*\*32\)"),
                      (["--out", "/dev/null/report"], "Not a directory")]:  # fmt: skip
        assert main(["reproduce", "--quiet", "--runs", "1", *bad]) == 2, bad
        error = capsys.readouterr().err
        assert re.search(says, error) and error.count("\n") == 1, (bad, error)
    assert main(["reproduce", "--bayes-runs", "-1", "--quiet", "--runs", "1"]) == 2
    assert "bayes_runs must be >= 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    "command",
    [["reproduce", "--runs", "1", "--quiet"], ["likelihood", "fit", "--out", "p.npz"],
     ["likelihood", "compare", "--quiet"], ["live", "--simulate", "--decisions", "1"]],
)  # fmt: skip
def test_every_command_names_a_bad_plug_in_in_one_line(command, capsys):
    refusals = [("no_such_module_xyz:Lik", "cannot import 'no_such_module_xyz'"),
                ("palpate.models:Nothing", "has no attribute 'Nothing'"),
                ("palpate.models:ClassSpace", "ClassSpace is not a likelihood")]  # fmt: skip
    for plug_in, says in refusals:
        assert main([*command, "--likelihood", plug_in]) == 2
        error = capsys.readouterr().err.strip()
        assert error.count("\n") == 0 and says in error and f"plug-in {plug_in!r}" in error


def test_live_simulate_then_replay(default_pair, tmp_path, capsys):
    params, session = tmp_path / "histogram.npz", tmp_path / "session"
    assert main(["likelihood", "fit", "--likelihood", "histogram", "--out", str(params)]) == 0
    args = ["live", "--simulate", "--decisions", "4", "--faults", "0.02", "--session",
            str(session), "--likelihood", "histogram", "--params", str(params), "--strategy",
            "active", "--threshold", "0.9", "--object", "ellipse"]  # fmt: skip
    assert main(args) == 0
    assert read_session(session).config["object"] == "ellipse"
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("decision")]
    assert len(lines) == 4 and all(", true " in line and line.endswith(" ms") for line in lines)
    assert re.search(r"frames dropped: \{'bad_dlc': \d+", out)
    params.rename(tmp_path / "moved.npz")  # the session replays from its own copy
    assert (session / "path.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["replay", str(session)]) == 0
    assert "4 decisions replayed, 4 as recorded; 0 taps left over" in capsys.readouterr().out
    assert (session / "replay.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["replay", str(session), "--likelihood", "gaussian-full"]) == 0  # refitted
    assert re.search(r"\d+ decisions replayed", capsys.readouterr().out)
    params = tmp_path / "moved.npz"
    assert main(["live", "--simulate", "--likelihood", "gaussian", "--params", str(params),
                 "--session", str(tmp_path / "other")]) == 2  # fmt: skip
    assert "holds histogram parameters, not gaussian" in capsys.readouterr().err
    assert main(["live", "--interface", "virtual"]) == 2
    assert "needs --interface, --channel and --rcx" in capsys.readouterr().err
    for board in ("16", "-1"):
        assert main(["live", "--simulate", "--board", board, "--session", str(tmp_path / "b")]) == 2
        assert "board must be in [0, 15]" in capsys.readouterr().err
    for bad, says in [(["--decisions", "0"], "--decisions must be >= 1"),
                      (["--faults", "0.6"], "--faults must be in [0, 0.5]"),
                      (["--start", "700", "10"], "x_mm=700 is outside the workspace")]:  # fmt: skip
        assert main(["live", "--simulate", "--session", str(tmp_path / "b"), *bad]) == 2
        assert says in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_live_on_the_real_rig_without_nxt_python_says_what_to_install(tmp_path, capsys):
    if importlib.util.find_spec("nxt") is not None:
        pytest.skip("nxt-python is installed: the brick would be searched for")
    session = tmp_path / "real"
    args = ["live", "--interface", "virtual", "--channel", "x", "--rcx", "rcxsim://",
            "--likelihood", "histogram", "--session", str(session)]  # fmt: skip
    assert main(args) == 2
    assert "pip install 'palpate[nxt]'" in capsys.readouterr().err
    assert read_session(session).status.startswith("ImportError: the NXT tapper")


def test_calibrate_writes_its_table_and_figure(monkeypatch, tmp_path, capsys):
    # worlds are measured in tests/analysis/test_calibration.py; here, curves whose errors grow
    # with the noise, so the search has something to find
    def measure(
        values, *, runs, decisions, seed, thresholds=CALIBRATION_THRESHOLDS, histogram=None
    ):
        t, scale = np.asarray(thresholds), values["noise_sd_counts"]
        return calibration_curves(40 * scale * (1 - t) + 5, 7 * scale * (1 - t) + 0.2,
                                  1 + 20 * t, thresholds=thresholds)  # fmt: skip

    monkeypatch.setattr(calibration, "measure", measure)
    out = tmp_path / "calibration"
    args = ["calibrate", "--design", "2", "--polish", "4", "--runs", "2", "--decisions", "2",
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    assert "within_30pc" in capsys.readouterr().out
    assert linked_files(out / "index.md") == ["calibration.png"]
    assert (out / "calibration.png").read_bytes()[:4] == b"\x89PNG"
    anchors, text = pd.read_csv(out / "anchors.csv"), (out / "index.md").read_text()
    assert ("Not within 30 %" in text) == (not anchors.within_30pc.all())  # which, how far
    for a in anchors[~anchors.within_30pc].itertuples():
        assert f"{a.value} at beta = {a.threshold:g}, {a.ratio:.2f} times the paper's" in text
    parameters = pd.read_csv(out / "parameters.csv").set_index("parameter")
    assert {"low", "high", "start", "calibrated", "reason"} <= set(parameters)
    history = pd.read_csv(out / "history.csv")
    assert len(history) >= 5 and parameters.calibrated.noise_sd_counts == pytest.approx(
        history.noise_sd_counts[history.objective.idxmin()]
    )
    sessions = pd.read_csv(out / "sessions.csv")
    smoothing = pd.read_csv(out / "smoothing.csv")
    assert smoothing.calibrated.sum() == 1 and set(smoothing.n_bins) == {50, 100, 200}
    assert smoothing[smoothing.n_bins == 100].pseudo_count.is_monotonic_increasing
    assert "criteria along the histogram's smoothing" in text
    pose = pd.read_csv(out / "fixed_pose.csv")
    assert pose.threshold.tolist() == list(CALIBRATION_THRESHOLDS)
    assert "more taps at one pose" in text
    assert sessions.world.unique().tolist() == [
        "calibrated", "without session_rest_sd_counts", "without session_gain_sd",
        "without session_placement_sd_mm", "one session"]  # fmt: skip
    assert main(["calibrate", "--runs", "1", "--out", str(tmp_path / "no")]) == 2
    assert "runs >= 2" in capsys.readouterr().err and not (tmp_path / "no").exists()


def bad_inputs(tmp_path):
    """Command lines a careless or hostile user might type, each with what its one line of
    refusal says: files that are empty, not netCDF or not there, sessions recorded wrong,
    settings out of range."""
    empty, text, missing = tmp_path / "empty.npz", tmp_path / "text.nc", str(tmp_path / "none")
    empty.touch()
    text.write_text("not netCDF")
    session = tmp_path / "bad-session"
    session.mkdir()
    start = {"event": "start", "likelihood": "histogram", "threshold": "high"}
    (session / "session.jsonl").write_text(json.dumps(start) + "\n")
    not_sweep = tmp_path / "not-a-sweep"
    not_sweep.mkdir()
    xr.Dataset({"x": ("a", [1.0])}).to_netcdf(not_sweep / "sweep.nc", engine="h5netcdf")
    out = str(tmp_path / "out")
    return [
        (["reproduce", "--strategies", ",", "--out", out], "strategies must be named"),
        (["reproduce", "--strategies", "active,active", "--out", out], "once each"),
        (["reproduce", "--thresholds", "0.5", "0.5", "--out", out], "must differ"),
        (["reproduce", "--seed", "99999999999999999999999", "--out", out], "seed must be in"),
        (["reproduce", "--likelihood", "nope", "--out", out], "unknown likelihood 'nope'"),
        (["reproduce", "--prior", str(empty), "--out", out], "empty"),
        (["reproduce", "--prior", str(text), "--out", out], "text.nc"),
        (["calibrate", "--runs", "1", "--out", out], "runs >= 2"),
        (["calibrate", "--seed", "-1", "--out", out], "--seed must be in"),
        (["sweep", str(text), "--out", out], "cannot read the sweep SPEC"),
        (["report", str(tmp_path), "--out", out], "no sweep at"),
        (["report", str(not_sweep), "--out", out], "is not a sweep's dataset"),
        (["report", str(text), "--out", out], "text.nc"),
        (["report", missing, "--out", out], "none"),
        (["live", "--simulate", "--decisions", "0", "--session", out], "--decisions"),
        (["live", "--simulate", "--board", "16", "--session", out], "board must be in"),
        (["live", "--simulate", "--seed", str(2**32), "--session", out], "--seed must be in"),
        (["live", "--interface", "virtual", "--session", out], "--interface, --channel"),
        (["live", "--simulate", "--params", str(empty), "--session", out], "empty"),
        (["replay", missing], "no session.jsonl"),
        (["replay", str(session)], "threshold"),
        (["dataset", "simulate", "--seed", "-1", "--out", out], "--seed must be in"),
        (["dataset", "info", str(text)], "not a netCDF"),
        (["dataset", "plot", missing, "--out", out + ".png"], "no dataset"),
        (["dataset", "collect", "--out", out], "--interface, --channel"),
        (["dataset", "collect", "--simulate", "--radius", "0", "--out", out], "--radius"),
        (["dataset", "collect", "--simulate", "--centre", "10", "10", "--out", out],
         "outside the workspace"),
        (["dataset", "collect", "--simulate", "--resume", "--out", out], "no collection"),
        (["dataset", "collect", "--simulate", "--out", str(text)], "exists"),
        (["likelihood", "fit", "--train", str(text), "--out", out], "not a netCDF"),
        (["likelihood", "fit", "--likelihood", "nope", "--out", out], "unknown likelihood"),
        (["likelihood", "compare", "--likelihoods", "nope", "--out", out], "unknown likelihood"),
    ]  # fmt: skip


def commands(parser, prefix=()) -> set:
    """Every command line's leading words (``("dataset", "plot")``, ...) ``parser`` takes."""
    sub = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not sub:
        return {prefix}
    return set().union(*(commands(p, (*prefix, name)) for name, p in sub[0].choices.items()))


def test_every_command_refuses_bad_input_in_one_line(tmp_path, capsys):
    table = bad_inputs(tmp_path)
    every = commands(build_parser())
    assert {next(c for c in every if tuple(argv[: len(c)]) == c) for argv, _ in table} == every
    wrong = []
    for argv, says in table:
        code, error = main(argv), capsys.readouterr().err.strip()
        one_line = error.startswith("palpate: error: ") and "\n" not in error
        if code != 2 or not one_line or says not in error:
            wrong.append((argv[:3], code, says, error[-300:]))
    assert not wrong, "\n".join(map(str, wrong))
    assert not (tmp_path / "out").exists()  # refused before any work


def test_the_command_gives_each_core_a_device_for_the_chains():
    """Before JAX's first operation the command makes the CPU a device a core, so the Bayesian
    comparison's chains run in parallel; in this process, where JAX already ran, the chains run
    one after another."""
    child = subprocess.run(
        [sys.executable, "-c", "from palpate.cli import _configure_jax; _configure_jax();"
         "import jax; from palpate.analysis.bayes import chain_method;"
         "from palpate.cores import usable_cores;"
         "print(jax.local_device_count(), usable_cores(), chain_method(2))"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    devices, cores, method = child.stdout.split()
    assert devices == cores and method == ("parallel" if int(cores) >= 2 else "sequential")
    assert jax.local_device_count() == 1 and bayes.chain_method(2) == "sequential"
