"""Named things by kind (likelihoods, strategies, forward models, confidences, objects): one
lookup and one error message for them all, in the library and on the command line."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

__all__ = ["Registry"]


class Registry(Mapping):
    """The names of one ``kind`` of thing, each with a factory of it (default settings).

    A mapping from name to factory, in the order given; `make` builds one by name.
    """

    def __init__(self, kind: str, factories: dict[str, Callable]):
        self.kind, self._factories = kind, dict(factories)

    def __getitem__(self, name: str) -> Callable:
        if name not in self._factories:
            raise ValueError(f"unknown {self.kind} {name!r}; choose one of {sorted(self)}")
        return self._factories[name]

    def __contains__(self, name) -> bool:  # Mapping's would call __getitem__ and raise
        return name in self._factories

    def get(self, name, default=None):
        return self._factories.get(name, default)

    def __iter__(self) -> Iterator[str]:
        return iter(self._factories)

    def __len__(self) -> int:
        return len(self._factories)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self)})"

    def make(self, name: str, *args, **kwargs):
        """The ``name`` thing, ``self[name](*args, **kwargs)``; ValueError naming the choices
        for an unknown name."""
        return self[name](*args, **kwargs)
