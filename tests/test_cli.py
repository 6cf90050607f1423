import numpy as np
import pandas as pd
import xarray as xr

from palpate.cli import main
from palpate.io import datasets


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


def test_reproduce_writes_results_and_figures(default_pair, tmp_path, capsys):
    out = tmp_path / "report"
    args = ["reproduce", "--runs", "2", "--decisions", "5", "--thresholds", "0", "0.5", "0.99",
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    results = xr.load_dataset(out / "results.nc", engine="h5netcdf")
    assert dict(results.taps.sizes) == {"strategy": 3, "threshold": 3, "run": 2, "decision": 5}
    assert list(results.strategy.values) == ["active", "weighted_prior", "weighted_posterior"]
    for name in ("angle_error_deg", "position_error_mm", "taps", "delta", "alpha",
                 "prediction_correct"):  # fmt: skip
        assert name in results
    assert list(results.threshold.values) == [0.0, 0.5, 0.99]
    assert results.alpha.sel(strategy="active").isnull().all()
    adaptive = results.alpha.sel(strategy="weighted_prior", decision=slice(2, None))
    assert ((adaptive >= 0) & (adaptive <= 1)).all()
    for figure in ("fig5_errors.png", "fig6_paths.png", "fig7_weighted_prior.png",
                   "fig8_weighted_posterior.png", "fig9_adaptation.png"):  # fmt: skip
        assert (out / figure).read_bytes()[:4] == b"\x89PNG"
    assert (out / "taps_to_reach.csv").exists()
    printed = capsys.readouterr().out
    assert "angle_error_deg" in printed and "taps to reach" in printed


def test_reproduce_takes_strategies_with_commas_and_the_adaptation_modes(default_pair, tmp_path):
    out = tmp_path / "report"
    args = ["reproduce", "--runs", "1", "--decisions", "4", "--thresholds", "0.9",
            "--strategies", "active,weighted_posterior", "--forward", "paper", "--confidence",
            "dbn", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    results = xr.load_dataset(out / "results.nc", engine="h5netcdf")
    assert list(results.strategy.values) == ["active", "weighted_posterior"]
    assert (results.attrs["forward"], results.attrs["confidence"]) == ("paper", "dbn")
    assert not (out / "fig7_weighted_prior.png").exists()
    assert (out / "fig8_weighted_posterior.png").exists()


def test_reproduce_refuses_bad_thresholds_and_strategies(default_pair, capsys):
    assert main(["reproduce", "--thresholds", "1.5", "--quiet", "--runs", "1"]) == 2
    assert "thresholds must be" in capsys.readouterr().err
    assert main(["reproduce", "--strategies", "active,greedy", "--quiet", "--runs", "1"]) == 2
    assert "unknown strategy 'greedy'" in capsys.readouterr().err
