"""Pattern generators, registered by name.

Each generator lives in its own module of this package and registers itself with `register` when
imported; modules that register nothing (shared helpers) are harmless. `names()` lists them
and `get(name)` returns the instance.
"""

from __future__ import annotations

from typing import ContextManager

from ..errors import ParamError
from ..registry import Registry
from .base import Generator, check_resolution

_REGISTRY: Registry[Generator] = Registry(__name__, __path__, "generator", ParamError)


def register(gen: Generator) -> Generator:
    """Add a generator instance to the registry (called by each generator module at import)."""
    return _REGISTRY.register(gen.name, gen)


def registered(gen: Generator) -> ContextManager[Generator]:
    """A with-block during which `gen` is registered (for test stand-ins; removed on exit)."""
    return _REGISTRY.registered(gen.name, gen)


def names() -> list[str]:
    """Registered generator names, sorted."""
    return _REGISTRY.names()


def get(name: str) -> Generator:
    """The generator called `name`, or a `ParamError` listing the known ones."""
    return _REGISTRY.get(name)


__all__ = ["Generator", "check_resolution", "get", "names", "register", "registered"]
