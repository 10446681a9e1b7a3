"""Differentiable filter nodes and fixed noise sources, registered by node type.

Each family module (blend, levels, colour, blur, warp, height, noise) holds pure torch functions
that can be used directly, and registers a `FilterDef` per node when imported. `names()` lists the
node types and `get(name)` returns one.
"""

from __future__ import annotations

from .registry import REGISTRY, FilterDef, register


def names() -> list[str]:
    """Registered node types, sorted."""
    return REGISTRY.names()


def get(name: str) -> FilterDef:
    """The node type called `name`, or a `GraphError` listing the known ones."""
    return REGISTRY.get(name)


__all__ = ["FilterDef", "get", "names", "register"]
