"""Perception strategies: where a decision's prior comes from, and what it decides on.

A strategy carries its own state from one decision to the next (a pytree in the experiments'
scan carry): `init` makes it, `prior` gives the log prior a decision starts from, and `conclude`
turns the posterior at the threshold into the posterior the decision is taken on, updating the
state. Active perception (the paper's Figure 4A) starts every decision from the flat prior and
decides on the posterior itself; the adaptive strategies plug in here.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import jax.numpy as jnp

from palpate.models.classes import ClassSpace

__all__ = ["STRATEGIES", "Active", "Strategy", "strategy_named"]


class Strategy(Protocol):
    name: str

    def init(self, classes: ClassSpace) -> Any: ...

    def prior(self, state, classes: ClassSpace) -> jnp.ndarray:
        """Log prior ``[n_classes]`` at the start of a decision."""
        ...

    def conclude(self, state, log_posterior, classes: ClassSpace):
        """``(log posterior to decide on [n_classes], next state)``."""
        ...


class Active(NamedTuple):
    """Active Bayesian perception: a flat prior (Eq. 2) for every decision, no memory."""

    name: str = "active"

    def init(self, classes: ClassSpace):
        return ()

    def prior(self, state, classes: ClassSpace):
        return classes.log_prior()

    def conclude(self, state, log_posterior, classes: ClassSpace):
        return log_posterior, state


STRATEGIES = {"active": Active}


def strategy_named(name: str) -> Strategy:
    """A strategy with default settings by name: one of `STRATEGIES`."""
    if name not in STRATEGIES:
        raise ValueError(f"unknown strategy {name!r}; choose one of {sorted(STRATEGIES)}")
    return STRATEGIES[name]()
