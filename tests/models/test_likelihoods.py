"""Every likelihood against exact enumeration of its numpyro program, and against brute force."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.scipy.special import logsumexp

from palpate.inference import decide
from palpate.io import datasets
from palpate.models import (
    ClassSpace,
    GaussianLikelihood,
    HistogramLikelihood,
    MixtureLikelihood,
    enumerate_posterior,
    likelihood_named,
)
from palpate.models.data import DatasetError
from palpate.testing import check_likelihood
from palpate.world import FingertipParams, simulate_taps

SPACE = ClassSpace()
LIKELIHOODS = {
    "histogram": HistogramLikelihood(),
    "gaussian": GaussianLikelihood(),
    "gaussian-full": GaussianLikelihood(covariance="full"),
    "mixture": MixtureLikelihood(n_iter=20),
}


@pytest.fixture(scope="module")
def fitted(default_pair):
    train, _ = default_pair
    return {name: (lik, lik.fit(train)) for name, lik in LIKELIHOODS.items()}


@pytest.fixture(scope="module")
def test_taps(default_pair):
    return default_pair[1]["taps"].values  # [orientation, step, sample, taxel]


def test_filter_matches_enumeration_of_the_program_on_the_default_classes(fitted, test_taps):
    """Four taps of one class, the sensor moving between them: to the band's end, past it (a tap
    of the end), and back. One likelihood here (enumerating 1296 classes is slow); all of them
    on the small class space below."""
    likelihood, params = fitted["gaussian-full"]
    taps, moves = test_taps[[12, 12, 12, 12], [43, 88, 89, 63]], np.array([0, 9, 3, -8])
    check_likelihood(likelihood, params, taps, moves=moves)
    exact = np.exp(enumerate_posterior(likelihood, params, taps, moves=moves))
    assert exact.max() > 5 * (1 / SPACE.n_classes)  # not a trivially flat posterior


# -- brute force on a small case ---------------------------------------------------------------

SMALL = ClassSpace(n_angles=4, n_positions=3, position_step_mm=6.0, steps_per_position=2)


@pytest.fixture(scope="module")
def small_train():
    return datasets.simulate("train", seed=3, classes=SMALL)


@pytest.fixture(scope="module")
def small_taps():
    return datasets.simulate("test", seed=3, classes=SMALL)["taps"].values  # [4, 6 steps, ...]


@pytest.fixture(scope="module")
def small_test(small_taps):
    return small_taps[:, ::3]


@pytest.mark.parametrize("name", LIKELIHOODS)
def test_filter_matches_enumeration_of_the_program(name, small_train, small_taps):
    """Taps along the small band (3 positions, 9 tracked past either end): to its end, past it
    and back; then, for the histogram and the Gaussian, from an informative prior."""
    likelihood = LIKELIHOODS[name]
    params = likelihood.fit(small_train, SMALL)
    taps = small_taps[1, [0, 4, 5, 2]]  # steps of positions 0, 2, 2 and 1
    check_likelihood(likelihood, params, taps, moves=np.array([0, 2, 3, -4]), classes=SMALL)
    if name not in ("histogram", "gaussian"):
        return  # the prior enters the program and the filter alike whatever the likelihood
    rng = np.random.default_rng(0)
    check_likelihood(likelihood, params, taps[:2], classes=SMALL,
                     angle_probs=rng.dirichlet(np.ones(4)),
                     position_probs=rng.dirichlet(np.ones(3), size=4))  # fmt: skip


def test_histogram_equals_a_per_sample_loop(small_train, small_test):
    likelihood = HistogramLikelihood(n_bins=20, pseudo_count=0.5)
    params = likelihood.fit(small_train, SMALL)
    raw = small_train["taps"].values.astype(float)  # [angle, step, sample, taxel]
    low, high = raw.min(), raw.max()
    width = (high - low) / 20
    tap = small_test[1, 1].astype(float)
    expected = np.zeros((4, 3))
    for a in range(4):
        for k in range(3):
            data = raw[a, 2 * k : 2 * k + 2]  # the two steps of position class k
            for taxel in range(12):
                counts = np.full(20, 0.5)
                for value in data[..., taxel].ravel():
                    counts[min(int((value - low) // width), 19)] += 1
                for value in tap[:, taxel]:
                    b = min(max(int((value - low) // width), 0), 19)
                    expected[a, k] += np.log(counts[b] / counts.sum()) / 1200  # Eq. 4: the mean
    got = np.asarray(likelihood.log_likelihood(params, tap))
    np.testing.assert_allclose(got, expected.ravel(), rtol=1e-5, atol=1e-6)


def test_histogram_is_the_posterior_predictive_of_its_dirichlet_prior(small_train, small_test):
    """Each class and taxel's bin probability is the Dirichlet-multinomial posterior predictive
    of one reading, given the class's training readings of that taxel."""
    likelihood = HistogramLikelihood(n_bins=20, pseudo_count=0.3)
    params = likelihood.fit(small_train, SMALL)
    bins = np.asarray(likelihood.observation(params, small_train["taps"].values))
    bins = bins.reshape(4, 3, -1, 12)  # [angle, position, reading, taxel]
    counts = (bins[..., None] == np.arange(20)).sum(2)  # [angle, position, taxel, bin]
    posterior = np.asarray(likelihood.bin_prior().concentration, np.float64) + counts
    one_reading = np.eye(20)
    predictive = np.array([[[scipy.stats.dirichlet_multinomial(alpha, 1).logpmf(one_reading)
                             for alpha in taxels] for taxels in row]
                           for row in posterior])  # [angle, position, taxel, bin]  # fmt: skip
    np.testing.assert_allclose(params.log_probs, predictive, atol=2e-6)


@pytest.mark.parametrize("covariance", ["diag", "full"])
def test_gaussian_equals_scipy_per_sample(covariance, small_train, small_test):
    likelihood = GaussianLikelihood(covariance=covariance, reduction="sum")
    params = likelihood.fit(small_train, SMALL)
    raw = small_train["taps"].values.astype(float).reshape(4, 3, -1, 12)
    tap = small_test[2, 0].astype(float)
    expected = []
    for a in range(4):
        for k in range(3):
            cov = np.cov(raw[a, k].T, bias=True)
            cov = (cov if covariance == "full" else np.diag(np.diag(cov))) + np.eye(12)
            gaussian = scipy.stats.multivariate_normal(raw[a, k].mean(0), cov)
            expected.append(gaussian.logpdf(tap).sum())
    got = np.asarray(likelihood.log_likelihood(params, tap))
    # float32 sufficient statistics of 100 samples: a few float32 ulps of the sums of squares,
    # which near-rest taxels (variance ~1 on a mean ~240) lose most of
    np.testing.assert_allclose(got, expected, rtol=1e-4)


def test_mixture_equals_scipy_per_sample_and_em_improves_the_fit(small_train, small_test):
    likelihood = MixtureLikelihood(n_components=3, reduction="sum")
    params = likelihood.fit(small_train, SMALL)
    tap = small_test[0, 1].astype(float)
    weights = np.asarray(jax.nn.softmax(params.logits, -1))
    loc, scale = np.asarray(params.loc), np.asarray(params.scale)
    expected = []
    for a in range(4):
        for k in range(3):
            per_component = [np.log(weights[a, k, j])
                             + scipy.stats.norm(loc[a, k, j], scale[a, k, j]).logpdf(tap).sum(-1)
                             for j in range(3)]  # fmt: skip
            expected.append(scipy.special.logsumexp(per_component, axis=0).sum())
    np.testing.assert_allclose(np.asarray(likelihood.log_likelihood(params, tap)), expected,
                               rtol=2e-5)  # fmt: skip
    # EM climbs: more iterations fit the training data at least as well
    train_taps = small_train["taps"].values.reshape(4, 3, 2, 100, 12)

    def train_fit(n_iter):
        lik = MixtureLikelihood(n_components=3, n_iter=n_iter, reduction="sum")
        p = lik.fit(small_train, SMALL)
        ll = lik.log_likelihood(p, train_taps)  # [4, 3, 2, 12 classes]
        return float(sum(ll[a, k, :, SMALL.index(k, a)].sum() for a in range(4) for k in range(3)))

    assert train_fit(30) >= train_fit(3) - 1e-3
    gaussian = GaussianLikelihood(reduction="sum")
    g = gaussian.log_likelihood(gaussian.fit(small_train, SMALL), train_taps)
    assert train_fit(30) > float(sum(g[a, k, :, SMALL.index(k, a)].sum()
                                     for a in range(4) for k in range(3)))  # fmt: skip


@pytest.mark.parametrize("name", LIKELIHOODS)
def test_mean_is_the_sum_over_samples_and_taxels(name, small_train, small_test):
    mean = type(LIKELIHOODS[name])(**{**vars(LIKELIHOODS[name]), "reduction": "mean"})
    total = type(LIKELIHOODS[name])(**{**vars(LIKELIHOODS[name]), "reduction": "sum"})
    taps = small_test[:2, :2]
    a = mean.log_likelihood(mean.fit(small_train, SMALL), taps)
    b = total.log_likelihood(total.fit(small_train, SMALL), taps)
    assert a.shape == (2, 2, SMALL.n_classes)
    np.testing.assert_allclose(a * 1200, b, rtol=1e-4)


@pytest.fixture(scope="module")
def static_log_liks(small_train):
    """Log-likelihoods of five taps of one class (edge under the sensor, 90 deg)."""
    likelihood = HistogramLikelihood(reduction="sum")
    params = likelihood.fit(small_train, SMALL)
    taps = simulate_taps(FingertipParams(), jax.random.PRNGKey(8), np.full(5, 90.0), 0.5)
    return likelihood.log_likelihood(params, taps)


@settings(max_examples=15, deadline=None)
@given(order=st.permutations(range(5)))
def test_static_posterior_does_not_depend_on_tap_order(order, static_log_liks):
    posterior = decide(SMALL.log_prior(), static_log_liks, 1.0, classes=SMALL).log_posterior
    permuted = static_log_liks[jnp.asarray(order)]
    permuted = decide(SMALL.log_prior(), permuted, 1.0, classes=SMALL).log_posterior
    np.testing.assert_allclose(np.exp(permuted), np.exp(posterior), atol=1e-6)
    assert np.exp(posterior).max() > 0.5  # the taps were informative


def test_histogram_never_gives_minus_infinity(fitted, test_taps):
    likelihood, params = fitted["histogram"]
    assert np.isfinite(params.log_probs).all()
    extreme = np.zeros((100, 12), np.uint8)  # values no training tap ever had
    assert np.isfinite(likelihood.log_likelihood(params, extreme)).all()


def test_one_tap_at_the_edge_points_to_the_right_angle(fitted, test_taps):
    """Sanity of the data and the fit: at the edge, one tap's MAP angle is within 15 deg (three
    classes; a broken fit errs about 90)."""
    for name in LIKELIHOODS:
        likelihood, params = fitted[name]
        log_lik = np.asarray(likelihood.log_likelihood(params, test_taps[:, 45]))  # [72, 1296]
        angle = log_lik.reshape(72, 72, 18)
        angle = logsumexp(angle, axis=-1).argmax(-1)
        error = np.minimum((angle - np.arange(72)) % 72, (np.arange(72) - angle) % 72) * 5
        assert error.mean() < 15, name


# -- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "taps, message",
    [(np.zeros((100, 11)), r"taps must have shape \[..., 100, 12\]"),
     (np.zeros(12), "taps must have shape"),
     (np.zeros((100, 12), bool), "integer or float counts, got dtype bool"),
     (np.zeros((100, 12), complex), "got dtype complex"),
     (np.full((100, 12), np.nan), "taps holds NaN")],
)  # fmt: skip
def test_bad_taps_are_refused(fitted, taps, message):
    likelihood, params = fitted["histogram"]
    with pytest.raises(ValueError, match=message):
        likelihood.log_likelihood(params, taps)


def test_class_space_must_match_the_fit(fitted, test_taps, default_pair):
    likelihood, params = fitted["gaussian"]
    other = ClassSpace(n_angles=36, position_step_mm=1.0)
    with pytest.raises(ValueError, match="36 angles x 18 positions, but the gaussian"):
        likelihood.model(params, test_taps[0, 0], classes=other)
    with pytest.raises(DatasetError, match="'orientation' has size 72, expected 36"):
        likelihood.fit(default_pair[0], other)


def test_bad_settings_and_names_are_refused():
    with pytest.raises(ValueError, match="reduction must be one of"):
        HistogramLikelihood(reduction="median")
    with pytest.raises(ValueError, match="bin_range"):
        HistogramLikelihood(bin_range="sample")
    with pytest.raises(ValueError, match="covariance"):
        GaussianLikelihood(covariance="spherical")
    with pytest.raises(ValueError, match="unknown likelihood 'kde'"):
        likelihood_named("kde")


def test_swapping_likelihoods_is_one_argument(fitted, test_taps):
    for name in LIKELIHOODS:
        likelihood = likelihood_named(name)
        params = fitted[name][1]
        out = likelihood.log_likelihood(params, jnp.asarray(test_taps[5, 40:42]))
        assert out.shape == (2, SPACE.n_classes)
