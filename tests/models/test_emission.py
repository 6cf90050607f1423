"""Likelihoods written as an emission alone: the derived fast paths against enumeration and the
hand-written Gaussian, the generic fit against the closed form, and bad plug-ins refused."""

import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import pytest
from numpyro.ops.indexing import Vindex

from palpate.io import datasets
from palpate.models import ClassSpace, EmissionLikelihood, GaussianLikelihood, likelihood_named
from palpate.testing import DiagonalGaussianEmission, check_likelihood

SMALL = ClassSpace(n_angles=4, n_positions=3, position_step_mm=6.0, steps_per_position=2)


class CoupledGaussian(DiagonalGaussianEmission):
    """The same, as a multivariate normal: taxels not independent to the fast path."""

    def emission(self, params, angle, position):
        loc, scale = (Vindex(params[k])[angle, position] for k in ("loc", "scale"))
        return dist.MultivariateNormal(loc, scale_tril=scale[..., None] * jnp.eye(12))


class FittedNormal(EmissionLikelihood):
    """A Normal per class and taxel, fitted by the generic maximum a posteriori."""

    def priors(self):
        return {"loc": dist.Normal(200.0, 100.0).expand([12]).to_event(1),
                "scale": dist.HalfNormal(50.0).expand([12]).to_event(1)}  # fmt: skip

    def emission(self, params, angle, position):
        loc, scale = (Vindex(params[k])[angle, position] for k in ("loc", "scale"))
        return dist.Normal(loc, scale).to_event(1)


@pytest.fixture(scope="module")
def small_pair():
    train = datasets.simulate("train", seed=3, classes=SMALL)
    return train, datasets.simulate("test", seed=3, classes=SMALL)["taps"].values


def test_the_derived_paths_match_enumeration_and_the_hand_written_gaussian(
    small_pair, default_pair
):
    train, test = small_pair
    likelihood = DiagonalGaussianEmission()
    params = likelihood.fit(train, SMALL)
    taps, moves = test[1, [0, 4, 5, 2]], np.array([0, 2, 3, -4])  # to the end, past it, back
    assert taps.dtype == np.uint8  # the counts' table path, then every sample under every class
    for dtype in (np.uint8, np.float32):
        check_likelihood(likelihood, params, taps.astype(dtype), moves=moves, classes=SMALL)
    hand = GaussianLikelihood()
    taps = default_pair[1]["taps"].values[::9, ::10].reshape(-1, 100, 12)  # 72 x 9 taps
    expected = hand.log_likelihood(hand.fit(default_pair[0]), taps)
    params = likelihood.fit(default_pair[0])
    for dtype in (np.uint8, np.float32):
        got = likelihood.log_likelihood(params, taps.astype(dtype))
        np.testing.assert_allclose(got, expected, rtol=2e-5, atol=2e-5)


def test_one_tap_by_its_distinct_readings_equals_the_batchs_histogram(small_pair):
    train, test = small_pair
    likelihood = DiagonalGaussianEmission()
    params = likelihood.fit(train, SMALL)
    noise = np.random.default_rng(0).integers(0, 256, (100, 12), dtype=np.uint8)  # ~1200 distinct
    for tap in (test[2, 3], noise):  # the few rows gathered alone, then all 1200
        batch = likelihood.log_likelihood(params, np.stack([tap, tap]))
        np.testing.assert_allclose(likelihood.log_likelihood(params, tap), batch[0], rtol=1e-5)


def test_coupled_emissions_take_the_chunked_path_with_any_chunk(small_pair):
    train, test = small_pair
    taps = test[:, ::4].reshape(-1, 100, 12)[:5]
    whole = CoupledGaussian(reduction="sum")
    params = whole.fit(train, SMALL)
    expected = DiagonalGaussianEmission(reduction="sum").log_likelihood(params, taps)
    for chunk_bytes in (1, 2**26):  # a tap at a time; all at once
        got = CoupledGaussian(reduction="sum", chunk_bytes=chunk_bytes).log_likelihood(params, taps)
        np.testing.assert_allclose(got, expected, rtol=1e-5)


def test_the_generic_fit_finds_each_classs_maximum_a_posteriori(small_pair):
    train, test = small_pair
    likelihood = FittedNormal(fit_steps=3000)
    params = likelihood.fit(train, SMALL)
    values = train["taps"].values.astype(np.float64).reshape(4, 3, -1, 12)
    assert likelihood.class_grid(params) == (4, 3)
    # the priors are broad: the MAP is (nearly) the sample mean and s.d., far within their
    # standard errors (the priors' pull is about 0.03 of one)
    sd = values.std(2)
    assert np.max(np.abs(params["loc"] - values.mean(2)) / (sd / np.sqrt(values.shape[2]))) < 0.05
    np.testing.assert_allclose(params["scale"], sd, rtol=0.01)
    check_likelihood(likelihood, params, test[1, 2], classes=SMALL)


class WrongEvent(DiagonalGaussianEmission):
    def emission(self, params, angle, position):
        return dist.Normal(Vindex(params["loc"])[angle, position], 1.0)  # batch (..., 12), no event


class NaNEmission(DiagonalGaussianEmission):
    def emission(self, params, angle, position):
        return dist.Normal(jnp.nan * Vindex(params["loc"])[angle, position], 1.0).to_event(1)


def test_bad_plug_ins_get_errors_naming_them(small_pair):
    train, test = small_pair
    params = DiagonalGaussianEmission().fit(train, SMALL)
    tap = test[0, 0]
    name = "tests.models.test_emission:WrongEvent"
    with pytest.raises(ValueError, match=f"{name}.*event shape \\(12,\\), got batch shape"):
        WrongEvent().log_likelihood(params, tap)
    nan = "NaNEmission: (emission.* fails: .*invalid loc|the emission's log_prob is NaN)"
    for dtype in (np.uint8, np.float32):  # numpyro's own check, or palpate's
        with pytest.raises(ValueError, match=nan):
            NaNEmission().log_likelihood(params, tap.astype(dtype))
    with pytest.raises(ValueError, match="Emission parameters were fitted for 4 x 3"):
        DiagonalGaussianEmission().check_params(params, ClassSpace())
    ragged = {"loc": params["loc"], "scale": params["scale"][:2]}
    with pytest.raises(ValueError, match="every parameter must lead with"):
        DiagonalGaussianEmission().class_grid(ragged)


@pytest.mark.parametrize(
    "name, message",
    [("no_such_module_xyz:Thing", "cannot import 'no_such_module_xyz': ModuleNotFoundError"),
     ("palpate.models:NoSuchLikelihood", "has no attribute 'NoSuchLikelihood'"),
     ("palpate.models:ClassSpace", "ClassSpace is not a likelihood: it has no name"),
     ("palpate.models:N_TAXELS_", "has no attribute"),
     ("gaussain", "unknown likelihood 'gaussain'; choose one of .* or name a plug-in")],
)  # fmt: skip
def test_plug_ins_are_found_by_reference_or_refused_in_one_line(name, message):
    with pytest.raises(ValueError, match=message):
        likelihood_named(name)


def test_a_plug_in_by_reference_and_by_entry_point(monkeypatch):
    made = likelihood_named("tests.models.test_emission:FittedNormal")
    assert isinstance(made, FittedNormal) and made.name == "tests.models.test_emission:FittedNormal"
    from importlib.metadata import EntryPoint

    from palpate.models import LIKELIHOODS

    entry = EntryPoint("normal", "tests.models.test_emission:FittedNormal", "palpate.likelihoods")
    monkeypatch.setattr(type(LIKELIHOODS), "installed", lambda self: {"normal": entry})
    assert isinstance(likelihood_named("normal"), FittedNormal)
    with pytest.raises(ValueError, match=r"choose one of \[.*'normal'"):
        likelihood_named("nothing")
