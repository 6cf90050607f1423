import jax
import pytest
import xarray as xr

from palpate.exploration import run_experiment
from palpate.exploration.experiment import RESULT_DIMS, RESULT_VARIABLES
from palpate.io.results import load_results, save_results, stream_results

SETTINGS = dict(strategies=("active", "weighted_prior"), thresholds=(0.99, 0.0), n_runs=3,
                n_decisions=4, key=jax.random.PRNGKey(1), progress=False)  # fmt: skip


@pytest.fixture(scope="module")
def results(fitted):
    likelihood, params, environment = fitted
    return run_experiment(likelihood, params, environment, **SETTINGS)


def test_results_hold_the_variables_the_loader_checks(results):
    assert sorted(results.data_vars) == sorted(RESULT_VARIABLES)
    assert all(results[v].dims == RESULT_DIMS for v in RESULT_VARIABLES if v != "run_key")


def test_results_round_trip(results, tmp_path):
    path = save_results(results, tmp_path / "deep" / "results.nc")
    loaded = load_results(path)
    xr.testing.assert_identical(loaded, results)


def test_what_is_not_results_is_refused(results, tmp_path):
    with pytest.raises(FileNotFoundError, match="no results file"):
        load_results(tmp_path / "missing.nc")
    save_results(results.drop_vars("lost"), tmp_path / "partial.nc")
    with pytest.raises(ValueError, match="does not hold experiment results.*no lost"):
        load_results(tmp_path / "partial.nc")
    flat = results.assign(taps=results.taps.isel(strategy=0))
    save_results(flat, tmp_path / "flat.nc")
    with pytest.raises(ValueError, match=r"taps not on \('strategy'"):
        load_results(tmp_path / "flat.nc")
    save_results(results.isel(run=slice(0, 0)), tmp_path / "empty.nc")
    with pytest.raises(ValueError, match="does not hold experiment results.*no runs"):
        load_results(tmp_path / "empty.nc")
    save_results(results.assign(taps=results.taps.astype(str)), tmp_path / "text.nc")
    with pytest.raises(ValueError, match="taps holds <U.*, not numbers"):
        load_results(tmp_path / "text.nc")
    (tmp_path / "garbage.nc").write_text("not netCDF")
    with pytest.raises(ValueError, match="garbage.nc is not a netCDF/HDF5 file"):
        load_results(tmp_path / "garbage.nc")


def test_streamed_results_are_the_results_in_memory(fitted, results, tmp_path):
    likelihood, params, environment = fitted
    path = tmp_path / "streamed" / "results.nc"
    streamed = run_experiment(likelihood, params, environment, store=stream_results(path),
                              attrs={"seed": 7}, **SETTINGS)  # fmt: skip
    assert streamed.attrs["seed"] == 7
    xr.testing.assert_identical(streamed.drop_attrs(), results.drop_attrs())
    # each block in its place: only the weighted prior adapts, and beta = 0 takes one tap
    assert streamed.alpha.sel(strategy="active").isnull().all()
    assert streamed.alpha.sel(strategy="weighted_prior", decision=3).notnull().all()
    taps = streamed.taps.mean(("run", "decision"))
    assert (taps.sel(threshold=0.0) == 1).all() and (taps.sel(threshold=0.99) > 1).all()
    xr.testing.assert_identical(load_results(path), streamed)
    assert not list(path.parent.glob(".*.part"))


def test_a_stream_that_fails_leaves_no_results_file(results, tmp_path):
    path = tmp_path / "results.nc"
    template = results.drop_vars(list(RESULT_VARIABLES[:-1]))

    def blocks():
        yield 0, 0, {name: results[name].values[0, 0] for name in RESULT_VARIABLES[:-1]}
        raise RuntimeError("the experiment died")

    with pytest.raises(RuntimeError, match="died"):
        stream_results(path)(template, blocks())
    assert list(tmp_path.iterdir()) == []
