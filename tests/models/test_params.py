import numpy as np
import pytest

from palpate.models import ClassPrior, likelihood_named
from palpate.models.params import load_params, load_prior, save_params, save_prior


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
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(ValueError, match="empty.npz is not a parameter file"):
        load_params(tmp_path / "empty.npz")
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


def test_a_class_prior_round_trips_and_bad_ones_are_refused(tmp_path):
    rng = np.random.default_rng(0)
    prior = ClassPrior(rng.dirichlet(np.ones(72)), rng.dirichlet(np.ones(18), size=72))
    loaded = load_prior(save_prior(tmp_path / "prior.npz", prior))
    np.testing.assert_allclose(loaded.angle_probs, prior.angle_probs, rtol=1e-6)
    np.testing.assert_allclose(loaded.position_probs, prior.position_probs, rtol=1e-6)
    shared = load_prior(save_prior(tmp_path / "shared.npz", ClassPrior(None, np.full(18, 1 / 18))))
    assert shared.angle_probs is None and shared.position_probs.shape == (18,)
    for arrays, message in [
        ({"angle_probs": np.full(36, 1 / 36)}, r"angle_probs must have shape \(72,\)"),
        ({"angle_probs": np.full(72, 1 / 70)}, "angle_probs must sum to 1"),
        ({"position_probs": -np.ones(18)}, "finite probabilities >= 0"),
        ({"angle": np.ones(72)}, "must hold angle_probs and/or position_probs"),
    ]:
        np.savez(tmp_path / "bad.npz", **arrays)
        with pytest.raises(ValueError, match=message):
            load_prior(tmp_path / "bad.npz")


def test_parameters_not_finite_real_numbers_are_neither_written_nor_read(tmp_path, default_pair):
    likelihood = likelihood_named("histogram")
    params = likelihood.fit(default_pair[0])
    with pytest.raises(ValueError, match="histogram parameters: low holds NaN or infinite"):
        save_params(tmp_path / "nan.npz", likelihood, params._replace(low=params.low * np.nan))
    path = save_params(tmp_path / "h.npz", likelihood, params)
    with np.load(path) as stored:
        arrays = {key: stored[key] for key in stored.files}
    bad = [("param_width", np.full(12, np.inf), "holds NaN or infinite"),
           ("param_low", np.array(["a"] * 12), "holds <U1, not real numbers")]  # fmt: skip
    for key, value, says in bad:
        np.savez(tmp_path / "bad.npz", **{**arrays, key: value})
        with pytest.raises(ValueError, match=f"bad.npz: histogram parameters: .* {says}"):
            load_params(tmp_path / "bad.npz")
