"""Pattern generators, registered by name.

Each generator lives in its own module of this package and registers itself with `register` when
imported; modules that register nothing (shared helpers) are harmless. `names()` lists them
and `get(name)` returns the instance.
"""

from __future__ import annotations

import pkgutil
from importlib import import_module

from ..errors import ParamError
from .base import Generator, check_resolution

_REGISTRY: dict[str, Generator] = {}
_LOADED = False


def register(gen: Generator) -> Generator:
    """Add a generator instance to the registry (called by each generator module at import)."""
    if gen.name in _REGISTRY and _REGISTRY[gen.name] is not gen:
        raise ValueError(f"generator '{gen.name}' registered twice")
    _REGISTRY[gen.name] = gen
    return gen


def _load() -> None:
    """Import every module of this package once; generator modules register themselves."""
    global _LOADED
    if not _LOADED:
        for info in pkgutil.iter_modules(__path__):
            import_module(f"{__name__}.{info.name}")
        _LOADED = True


def names() -> list[str]:
    """Registered generator names, sorted."""
    _load()
    return sorted(_REGISTRY)


def get(name: str) -> Generator:
    """The generator called `name`, or a `ParamError` listing the known ones."""
    _load()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ParamError(f"unknown generator '{name}' (known: {', '.join(sorted(_REGISTRY))})") from None


__all__ = ["Generator", "check_resolution", "get", "names", "register"]
