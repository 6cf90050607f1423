"""Perception strategies: active perception now; the forward model, PIG learning, confidence and
the weighted prior and posterior strategies plug in through `Strategy`."""

from palpate.adaptation.strategies import STRATEGIES, Active, Strategy, strategy_named

__all__ = ["STRATEGIES", "Active", "Strategy", "strategy_named"]
