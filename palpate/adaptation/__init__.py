"""Perception strategies: active perception, and the adaptive weighted prior and posterior with
their forward model (Delta learnt by PIG, or by a Dirichlet-categorical) and confidence (the
paper's, or a dynamic Bayesian network)."""

from palpate.adaptation.confidence import (
    CONFIDENCES,
    DbnConfidence,
    PaperConfidence,
    confidence_named,
)
from palpate.adaptation.forward import (
    FORWARD_MODELS,
    BayesForward,
    PigForward,
    forward_named,
    predict,
    uniform_positions,
)
from palpate.adaptation.strategies import (
    STRATEGIES,
    Active,
    Adaptation,
    Strategy,
    Weighted,
    strategy_named,
)

__all__ = [
    "CONFIDENCES",
    "FORWARD_MODELS",
    "STRATEGIES",
    "Active",
    "Adaptation",
    "BayesForward",
    "DbnConfidence",
    "PaperConfidence",
    "PigForward",
    "Strategy",
    "Weighted",
    "confidence_named",
    "forward_named",
    "predict",
    "strategy_named",
    "uniform_positions",
]
