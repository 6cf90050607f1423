import os

import jax
import pytest
from hypothesis import settings

from palpate.cli import main

# no deadlines: a property's first example may compile, and CI machines are shared; speed is
# measured in benchmarks/, never in tests
settings.register_profile("palpate", deadline=None)
settings.load_profile("palpate")

# fixtures too costly to build on every xdist worker (a module's are built once a worker): their
# tests share one worker
SHARED = ("comparison", "swept", "results")


def pytest_collection_modifyitems(items):
    for item in items:
        for name in SHARED:
            if name in item.fixturenames:
                item.add_marker(pytest.mark.xdist_group(name))


@pytest.fixture(autouse=True, scope="session")
def _compiled_once(tmp_path_factory):
    """One persistent JAX compilation cache for the session, its xdist workers and the processes
    they start (sweeps' workers, killed sessions): a program compiled by one test is served to
    the next that builds it again (experiments jit afresh at every call), not compiled twice.
    Every program, as the ``palpate`` command caches them (`palpate.cli._configure_jax`), not
    only those over JAX's default second."""
    root = tmp_path_factory.getbasetemp()
    cache = (root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root) / "jax-cache"
    cache.mkdir(exist_ok=True)
    for name, value in (("jax_compilation_cache_dir", str(cache)),
                        ("jax_persistent_cache_min_compile_time_secs", 0.0)):  # fmt: skip
        os.environ[name.upper()] = str(value)
        jax.config.update(name, value)
    jax.devices()  # the backends start here, one CPU device, whatever a test's `main` asks for


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """Default datasets are cached in a per-session directory, never in the user's cache."""
    os.environ["PALPATE_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="session")
def simulated_dir(tmp_path_factory):
    """``palpate dataset simulate --out DIR``, run once for the whole session."""
    out = tmp_path_factory.mktemp("simulated")
    assert main(["dataset", "simulate", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def default_pair(_private_cache):
    """The built-in simulated (train, test) datasets."""
    from palpate.io import datasets

    return datasets.default("train"), datasets.default("test")


@pytest.fixture(scope="session")
def fitted(default_pair):
    """The full-covariance Gaussian fitted on the default training set, and the default test
    set as an environment."""
    from palpate.exploration import DatasetEnvironment
    from palpate.models import GaussianLikelihood

    likelihood = GaussianLikelihood(covariance="full")
    return likelihood, likelihood.fit(default_pair[0]), DatasetEnvironment(default_pair[1])


@pytest.fixture(scope="session")
def comparison():
    """Synthetic paired results with a known difference and their Bayesian comparison
    (`tests.analysis.synthetic.bayesian_case`): NUTS is costly, so fitted once for every test
    that needs a fitted comparison."""
    from tests.analysis.synthetic import bayesian_case

    return bayesian_case()
