"""Named things by kind (likelihoods, strategies, forward models, confidences, objects): one
lookup and one error message for them all, in the library and on the command line.

A registry may take plug-ins: a ``module:Name`` reference to any importable factory (a class, a
function), and the names an installed package declares in the registry's entry-point group
(``[project.entry-points."palpate.likelihoods"]`` in its pyproject.toml).
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable, Iterator, Mapping

__all__ = ["Registry"]


class Registry(Mapping):
    """The names of one ``kind`` of thing, each with a factory of it (default settings).

    A mapping from the built-in names to their factories, in the order given; `make` builds one
    by name, built-in or plug-in.

    Args:
        kind: what the things are, for messages.
        factories: the built-in names and their factories.
        group: the entry-point group of installed plug-ins (None: no plug-ins).
        check: raises TypeError unless a plug-in's product is such a thing.
    """

    def __init__(self, kind: str, factories: dict[str, Callable], *, group: str | None = None,
                 check: Callable[[object], None] | None = None):  # fmt: skip
        self.kind, self._factories, self.group, self._check = kind, dict(factories), group, check

    def __getitem__(self, name: str) -> Callable:
        if name not in self._factories:
            raise ValueError(f"unknown {self.kind} {name!r}; choose one of {self._choices()}")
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

    def installed(self) -> dict[str, importlib.metadata.EntryPoint]:
        """The plug-ins installed packages declare in the group, by name."""
        if self.group is None:
            return {}
        return {ep.name: ep for ep in importlib.metadata.entry_points(group=self.group)}

    def make(self, name: str, *args, **kwargs):
        """The ``name`` thing, ``factory(*args, **kwargs)``. ValueError naming the choices for an
        unknown name; for a plug-in that cannot be imported, lacks the attribute or makes
        something that is not a ``kind``, ValueError naming the plug-in."""
        if name in self._factories or self.group is None:
            return self[name](*args, **kwargs)
        factory = self._plugin(name)
        try:
            made = factory(*args, **kwargs)
            if self._check is not None:
                self._check(made)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{self.kind} plug-in {name!r}: {error}") from error
        return made

    def _plugin(self, name: str) -> Callable:
        entry = self.installed().get(name)
        if entry is None and ":" not in name:
            raise ValueError(f"unknown {self.kind} {name!r}; choose one of {self._choices()}, "
                             "or name a plug-in as module:Name")  # fmt: skip
        reference = entry.value if entry is not None else name
        module_name, _, attribute = reference.partition(":")
        try:
            module = importlib.import_module(module_name)
        except Exception as error:  # a plug-in's import can fail in any way
            raise ValueError(f"{self.kind} plug-in {name!r}: cannot import {module_name!r}: "
                             f"{type(error).__name__}: {error}") from error  # fmt: skip
        factory = module
        for part in attribute.split("."):
            factory = getattr(factory, part, None) if part else None
            if factory is None:
                raise ValueError(f"{self.kind} plug-in {name!r}: module {module_name!r} has no "
                                 f"attribute {attribute!r}")  # fmt: skip
        if not callable(factory):
            raise ValueError(f"{self.kind} plug-in {name!r}: {attribute!r} is not a class or "
                             "function")  # fmt: skip
        return factory

    def _choices(self) -> list[str]:
        return sorted({*self._factories, *self.installed()})
