"""Registries of interchangeable parts (kernels, operator families, distributions, ...).

A campaign names a part by a plain string; a test loops over every registered name.
"""

from __future__ import annotations

import difflib
from typing import Callable, Generic, Iterable, Iterator, TypeVar

T = TypeVar("T")


class UnknownNameError(ValueError):
    """A name that is not registered; the message lists the allowed names."""


def did_you_mean(name: object, allowed: Iterable[str]) -> str:
    """``" (did you mean 'taylor_green'?)"`` for a near miss of ``allowed``; empty otherwise.

    Near: difflib's similarity ratio of at least 0.6, case ignored.
    """
    if not isinstance(name, str):
        return ""
    choices = {choice.lower(): choice for choice in allowed}
    close = difflib.get_close_matches(name.lower(), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {choices[close[0]]!r}?)" if close else ""


class Registry(Generic[T]):
    """A mapping from names to parts of one kind.

    Parameters
    ----------
    kind
        What the parts are, used in error messages (``"kernel"``, ``"distribution"``).
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator that registers a part under ``name``."""

        def decorate(item: T) -> T:
            if name in self._items:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self._items[name] = item
            return item

        return decorate

    def add(self, name: str, item: T) -> T:
        """Register ``item`` under ``name`` and return it."""
        return self.register(name)(item)

    def __getitem__(self, name: str) -> T:
        try:
            return self._items[name]
        except (KeyError, TypeError):
            allowed = ", ".join(self._items)
            hint = did_you_mean(name, self._items)
            raise UnknownNameError(f"unknown {self.kind} {name!r}{hint}; allowed: {allowed}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def names(self) -> list[str]:
        """The registered names, in registration order."""
        return list(self._items)
