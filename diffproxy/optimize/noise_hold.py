"""Holding the nodes a noise source feeds in the stages that render through the learned proxies.

Why (issue 13, item 5, measured on the photo benchmark): the brick proxy draws its pattern 2.5–18×
fainter than the real generator at the same parameters, so through the proxies the only way Stage II
finds to supply the texture energy a photo's Gram asks for is to turn up the blends a white-noise or
other noise source feeds (speckle in the albedo and the normals); the real generators then keep the
speckle. Held there, those parameters stay free in the stages with the real or exact generators.
"""

from __future__ import annotations

from typing import Callable

from ..filters import REGISTRY
from ..graph import Graph, GraphParameters


def noise_fed_nodes(graph: Graph) -> list[str]:
    """Nodes with an input from a noise source: a filter node type with no inputs and nothing to optimise
    (perlin, clouds, white noise, …)."""
    sources = {nid for nid, node in graph.nodes.items()
               if node.type in REGISTRY.names() and not REGISTRY.get(node.type).inputs
               and not REGISTRY.get(node.type).optimizable}
    return [nid for nid, node in graph.nodes.items() if sources & set(node.inputs.values())]


def hold_gradients(theta: GraphParameters, nodes: list[str]) -> Callable[[], None] | None:
    """A `run_adam` gradient mask that zeroes the columns of `nodes`' parameters (None if they have
    none). Adam moves a parameter whose gradient has always been zero by exactly zero."""
    held = set(nodes)
    masks = [(t, [j for j, r in enumerate(refs) if r.node in held])
             for t, refs in ((theta.theta_g, theta.refs_g), (theta.theta_f, theta.refs_f))]
    masks = [(t, cols) for t, cols in masks if cols]
    if not masks:
        return None

    def mask() -> None:
        for t, cols in masks:
            if t.grad is not None:
                t.grad[..., cols] = 0
    return mask
