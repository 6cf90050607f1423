import pytest

from palpate.adaptation import CONFIDENCES, FORWARD_MODELS, STRATEGIES, strategy_named
from palpate.models import LIKELIHOODS
from palpate.registry import Registry
from palpate.world import OBJECTS


def test_a_registry_builds_by_name_in_order_and_names_the_choices():
    made = Registry("shape", {"square": lambda side=1: ("square", side), "disc": dict})
    assert list(made) == ["square", "disc"] and len(made) == 2 and "disc" in made
    assert "cube" not in made and made.get("cube") is None
    assert made.make("square", side=3) == ("square", 3)
    choices = r"unknown shape 'cube'; choose one of \['disc', 'square'\]"
    with pytest.raises(ValueError, match=choices):
        made.make("cube")
    with pytest.raises(ValueError, match="unknown shape"):
        made["cube"]


@pytest.mark.parametrize(
    "registry, kind",
    [(LIKELIHOODS, "likelihood"), (STRATEGIES, "strategy"), (FORWARD_MODELS, "forward model"),
     (CONFIDENCES, "confidence"), (OBJECTS, "object")],
)  # fmt: skip
def test_every_named_thing_has_one_lookup_and_one_message(registry, kind):
    assert registry.kind == kind
    with pytest.raises(ValueError, match=f"unknown {kind} 'nothing'; choose one of"):
        registry.make("nothing")


def test_a_strategy_is_named_with_its_learners():
    strategy = strategy_named("weighted_posterior", "bayes", "dbn")
    assert (strategy.name, strategy.weigh) == ("weighted_posterior", "posterior")
    assert type(strategy.forward).__name__ == "BayesForward"
    assert strategy_named("active", "bayes").name == "active"
    with pytest.raises(ValueError, match="unknown strategy 'greedy'"):
        strategy_named("greedy", "nothing")  # the strategy's name is checked first
