"""Declarative numpyro models: the specification of the probabilistic model."""

from palpate.models.classes import ClassSpace

__all__ = ["ClassSpace"]
