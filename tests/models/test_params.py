import numpy as np
import pytest

from palpate.models import likelihood_named
from palpate.models.params import load_params, save_params


@pytest.mark.parametrize("name", ["histogram", "gaussian-full", "mixture"])
def test_parameters_round_trip_through_a_file(tmp_path, default_pair, name):
    train, test = default_pair
    likelihood = likelihood_named(name)
    params = likelihood.fit(train)
    loaded_likelihood, loaded = load_params(save_params(tmp_path / "p.npz", likelihood, params))
    assert loaded_likelihood.name == name and type(loaded) is type(params)
    taps = test["taps"].values[::9, ::30].reshape(-1, 100, 12)
    np.testing.assert_array_equal(loaded_likelihood.log_likelihood(loaded, taps),
                                  likelihood.log_likelihood(params, taps))  # fmt: skip


def test_what_is_not_a_parameter_file_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="no parameter file"):
        load_params(tmp_path / "absent.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ValueError, match="not a parameter file"):
        load_params(tmp_path / "text.npz")
    np.savez(tmp_path / "anonymous.npz", param_loc=np.zeros(3))
    with pytest.raises(ValueError, match="names no likelihood"):
        load_params(tmp_path / "anonymous.npz")
    np.savez(tmp_path / "partial.npz", likelihood="gaussian", param_loc=np.zeros(3))
    with pytest.raises(ValueError, match=r"holds \['loc'\]; gaussian parameters are"):
        load_params(tmp_path / "partial.npz")


def test_a_plug_ins_dict_of_parameters_round_trips_under_its_reference(tmp_path, default_pair):
    train, test = default_pair
    likelihood = likelihood_named("palpate.testing:DiagonalGaussianEmission")
    params = likelihood.fit(train)
    loaded_likelihood, loaded = load_params(save_params(tmp_path / "p.npz", likelihood, params))
    assert loaded_likelihood.name == "palpate.testing:DiagonalGaussianEmission"
    assert sorted(loaded) == ["loc", "scale"]
    taps = test["taps"].values[::9, ::30].reshape(-1, 100, 12)
    np.testing.assert_array_equal(loaded_likelihood.log_likelihood(loaded, taps),
                                  likelihood.log_likelihood(params, taps))  # fmt: skip
