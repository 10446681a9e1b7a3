"""A name → object registry filled by the modules of a package on first use.

Generators and filter nodes both register themselves when their module is imported; the registry
imports every module of its package once, the first time a name is asked for.
"""

from __future__ import annotations

import pkgutil
from contextlib import contextmanager
from importlib import import_module
from typing import Generic, Iterator, TypeVar

from .errors import DiffproxyError

T = TypeVar("T")


class Registry(Generic[T]):
    def __init__(self, package: str, path: list[str], kind: str, error: type[DiffproxyError]):
        self._package, self._path, self._kind, self._error = package, path, kind, error
        self._items: dict[str, T] = {}
        self._loaded = False

    def register(self, name: str, item: T) -> T:
        """Add `item` under `name` (registering the same object again is harmless)."""
        if name in self._items and self._items[name] is not item:
            raise ValueError(f"{self._kind} '{name}' registered twice")
        self._items[name] = item
        return item

    @contextmanager
    def registered(self, name: str, item: T) -> Iterator[T]:
        """`item` registered under `name` for the duration of a with-block, then removed: stand-ins
        that tests add never leak into other tests, whatever the collection order."""
        self.register(name, item)
        try:
            yield item
        finally:
            self._items.pop(name, None)

    def _load(self) -> None:
        if not self._loaded:
            for info in pkgutil.iter_modules(self._path):
                import_module(f"{self._package}.{info.name}")
            self._loaded = True

    def names(self) -> list[str]:
        self._load()
        return sorted(self._items)

    def get(self, name: str) -> T:
        """The item called `name`, or the registry's error listing the known names."""
        self._load()
        try:
            return self._items[name]
        except KeyError:
            raise self._error(f"unknown {self._kind} '{name}' (known: {', '.join(sorted(self._items))})") from None
