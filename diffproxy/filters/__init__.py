"""Differentiable filter nodes and fixed noise sources, registered by node type.

Each family module (blend, levels, colour, blur, warp, height, noise) holds pure torch functions
that can be used directly, and registers a `FilterDef` per node when imported. `names()` lists the
node types and `get(name)` returns one.
"""

from __future__ import annotations

import pkgutil
from importlib import import_module

from ..errors import GraphError
from .registry import _REGISTRY, FilterDef, register

_LOADED = False


def _load() -> None:
    """Import every module of this package once; family modules register their nodes."""
    global _LOADED
    if not _LOADED:
        for info in pkgutil.iter_modules(__path__):
            import_module(f"{__name__}.{info.name}")
        _LOADED = True


def names() -> list[str]:
    """Registered node types, sorted."""
    _load()
    return sorted(_REGISTRY)


def get(name: str) -> FilterDef:
    """The node type called `name`, or a `GraphError` listing the known ones."""
    _load()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise GraphError(f"unknown filter '{name}' (known: {', '.join(sorted(_REGISTRY))})") from None


__all__ = ["FilterDef", "get", "names", "register"]
