import h5py
import numpy as np
import pytest
import xarray as xr

from palpate.io import DatasetError, datasets
from palpate.models import ClassSpace
from palpate.world import FingertipParams

SMALL = ClassSpace(n_angles=6, n_positions=6, position_step_mm=3.0, steps_per_position=1)


@pytest.fixture(scope="module")
def small():
    return datasets.simulate("train", seed=0, classes=SMALL)


def test_save_load_round_trip(tmp_path, small):
    path = datasets.save(small, tmp_path / "nested" / "train.nc", SMALL)
    loaded = datasets.load(path, SMALL)
    xr.testing.assert_identical(loaded, small)
    assert loaded["taps"].dtype == np.uint8
    assert not list(tmp_path.rglob("*.part"))


def test_same_seed_same_data_other_seed_or_split_other_data(small):
    again = datasets.simulate("train", seed=0, classes=SMALL)
    np.testing.assert_array_equal(again["taps"], small["taps"])
    other_seed = datasets.simulate("train", seed=1, classes=SMALL)
    other_split = datasets.simulate("test", seed=0, classes=SMALL)
    for other in (other_seed, other_split):
        differing = (other["taps"].values != small["taps"].values).mean()
        assert differing > 0.3  # the noise differs everywhere, not in a few taps


def write(ds, path):
    ds.to_netcdf(path, engine="h5netcdf")
    return path


@pytest.mark.parametrize(
    "corrupt, message",
    [
        (lambda ds: ds.rename({"taps": "pressure"}), "no variable 'taps'"),
        (lambda ds: ds.transpose("step", "orientation", "sample", "taxel"), "dims"),
        (lambda ds: ds.isel(taxel=slice(0, 11)), "'taxel' has size 11, expected 12"),
        (lambda ds: ds.isel(sample=slice(0, 50)), "'sample' has size 50, expected 100"),
        (lambda ds: ds.assign(taps=ds.taps.astype("int16")), "dtype int16"),
        (lambda ds: ds.assign(taps=ds.taps.astype(float).where(ds.taps < 200)), "NaN"),
        (lambda ds: ds.assign(taps=ds.taps.astype(float) * 2), "expected 0-255"),
        (lambda ds: ds.drop_vars("displacement_mm"), "missing coordinate 'displacement_mm'"),
        (lambda ds: ds.drop_vars("orientation_deg"), "missing coordinate 'orientation_deg'"),
        (lambda ds: ds.assign_coords(orientation_deg=("orientation", -ds.orientation_deg.data)),
         "'orientation_deg' is not strictly increasing"),
        (lambda ds: ds.assign_coords(displacement_mm=("step", ds.displacement_mm.values * 2)),
         "'displacement_mm' runs 0..30 in steps of 6, expected 0..15 in steps of 3"),
    ],
)  # fmt: skip
def test_load_names_the_problem(tmp_path, small, corrupt, message):
    path = write(corrupt(small), tmp_path / "bad.nc")
    with pytest.raises(DatasetError, match=message) as error:
        datasets.load(path, SMALL)
    assert str(path) in str(error.value)


def test_load_reports_every_problem_at_once(tmp_path, small):
    bad = small.assign(taps=small.taps.astype(float).where(small.taps < 200)).drop_vars("taxel")
    with pytest.raises(DatasetError) as error:
        datasets.load(write(bad, tmp_path / "bad.nc"), SMALL)
    text = str(error.value)
    assert "dtype float64" in text and "NaN" in text and "missing coordinate 'taxel'" in text


def test_load_refuses_a_file_of_the_wrong_class_space(tmp_path, small):
    with pytest.raises(DatasetError, match="'orientation' has size 6, expected 72"):
        datasets.load(write(small, tmp_path / "small.nc"))


def test_load_missing_or_foreign_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no dataset"):
        datasets.load(tmp_path / "absent.nc")
    (tmp_path / "text.nc").write_text("not a dataset")
    with pytest.raises(DatasetError, match="not a netCDF"):
        datasets.load(tmp_path / "text.nc")


@pytest.mark.parametrize("storage", ["external", "virtual", "link"])
def test_load_refuses_a_file_that_keeps_data_elsewhere(tmp_path, storage):
    secret = tmp_path / "secret.bin"
    secret.write_bytes(bytes(range(256)) * 5)
    path = datasets.save(_session(), tmp_path / "taps.nc")
    with h5py.File(path, "a") as file:
        if storage == "external":
            file.create_dataset("stolen", (1280,), "u1", external=[(str(secret), 0, 1280)])
        elif storage == "virtual":
            layout = h5py.VirtualLayout((3,), "f8")
            layout[:] = h5py.VirtualSource(str(tmp_path / "other.h5"), "x", (3,))
            file.create_virtual_dataset("stolen", layout)
        else:
            file["stolen"] = h5py.ExternalLink(str(tmp_path / "other.h5"), "/x")
    with pytest.raises(DatasetError, match="keeps data outside itself .* stolen.*; refused"):
        datasets.load(path)


def test_save_refuses_an_invalid_dataset(tmp_path, small):
    with pytest.raises(DatasetError, match="dataset to save"):
        datasets.save(small.drop_vars("taxel"), tmp_path / "x.nc", SMALL)
    assert not list(tmp_path.iterdir())


def test_unknown_split_is_refused():
    with pytest.raises(ValueError, match="split must be one of"):
        datasets.default("validation")


def test_default_is_built_once_and_cached(simulated_dir):
    train = datasets.default("train")
    cached = datasets.cached_path("train")
    assert cached.is_file() and cached.parent == datasets.cache_dir()
    mtime = cached.stat().st_mtime_ns
    np.testing.assert_array_equal(datasets.default("train")["taps"], train["taps"])
    assert cached.stat().st_mtime_ns == mtime  # served from the cache, not rebuilt
    other = datasets.cached_path("train", params=FingertipParams(noise_sd_counts=1.0))
    assert other != cached and other.parent == cached.parent  # another fingertip, another file
    # the CLI's seed-0 collection is the same data as the built-in default
    cli = datasets.load(simulated_dir / "train.nc")
    np.testing.assert_array_equal(cli["taps"], train["taps"])


def _session(n_taps=3):
    taps = np.full((n_taps, 100, 12), 240, np.uint8)
    return xr.Dataset({"taps": (("tap", "sample", "taxel"), taps),
                       "x_mm": ("tap", np.arange(n_taps, dtype=float)),
                       "y_mm": ("tap", np.zeros(n_taps)),
                       "decision": ("tap", np.zeros(n_taps, int))})  # fmt: skip


def test_a_live_sessions_taps_load_as_a_session(tmp_path):
    path = datasets.save(_session(), tmp_path / "taps.nc")
    loaded = datasets.load(path)
    xr.testing.assert_identical(loaded, _session())
    assert "tap=3, sample=100, taxel=12" in datasets.describe(loaded)
    assert "counts: none (no taps)" in datasets.describe(_session().isel(tap=slice(0, 0)))


@pytest.mark.parametrize(
    "corrupt, message",
    [
        (lambda ds: ds.drop_vars("decision"), "missing variable 'decision'"),
        (lambda ds: ds.isel(sample=slice(0, 99)), "'sample' has size 99, expected 100"),
        (lambda ds: ds.assign(taps=ds.taps.astype("int16")), "dtype int16"),
        (lambda ds: ds.assign(x_mm=(("tap", "taxel"), np.zeros((3, 12)))), "'x_mm' has dims"),
    ],
)  # fmt: skip
def test_a_bad_session_names_the_problem(tmp_path, corrupt, message):
    path = write(corrupt(_session()), tmp_path / "bad.nc")
    with pytest.raises(DatasetError, match=f"not a valid tap session:\n- .*{message}"):
        datasets.load(path)


def test_train_and_test_are_two_sessions(default_pair):
    """Air taps of the two default collections differ per taxel by more than the noise within
    one session: each collection has its own rest levels (and gains, and object placement).
    A tap's samples share its rest level's drift, so the noise of a mean is that of tap means."""
    # the band's last 1.4 mm, in air (tests/world/test_fingertip.py); a mean per tap
    train, test = (ds["taps"].values[:, -7:].astype(float).mean(-2).reshape(-1, 12)
                   for ds in default_pair)  # fmt: skip
    between = train.mean(0) - test.mean(0)
    se = np.sqrt(train.var(0, ddof=1) / len(train) + test.var(0, ddof=1) / len(test))
    sessions = np.subtract(*(np.asarray(ds.attrs["session_rest_counts"]) for ds in default_pair))
    assert ((between / se) ** 2).sum() > 100  # chi-square, 12 dof: p < 1e-15 for one session
    np.testing.assert_array_less(np.abs(between - sessions), 4 * se)  # the sessions' draws
    apart = np.abs(sessions) > 4 * se  # taxels whose two draws did not land close by chance
    assert apart.sum() >= 6 and (np.abs(between[apart]) > 3 * se[apart]).all()
