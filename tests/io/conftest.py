import pytest

from palpate.adaptation import strategy_named
from palpate.io.live import LivePerception


@pytest.fixture(scope="session")
def perception(fitted):
    """Online perception (the full Gaussian, the weighted prior learning Delta by Bayes),
    compiled."""
    likelihood, params, _ = fitted
    live = LivePerception(likelihood, params, strategy_named("weighted_prior", "bayes"),
                          threshold=0.5)  # fmt: skip
    live.warm_up()
    return live
