"""Holding the nodes a noise source feeds in the stages that render through the learned proxies, or
pulling them towards the graph's values in every gradient stage (`NoisePrior`).

Why (issue 13, item 5, measured on the photo benchmark): the brick proxy draws its pattern 2.5–18×
fainter than the real generator at the same parameters, so through the proxies the only way Stage II
finds to supply the texture energy a photo's Gram asks for is to turn up the blends a white-noise or
other noise source feeds (speckle in the albedo and the normals); the real generators then keep the
speckle. Held there, those parameters stay free in the stages with the real or exact generators.
"""

from __future__ import annotations

from typing import Callable

import torch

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


class NoisePrior:
    """`weight` × the squared distance of the noise-fed nodes' parameters (artist-normalised, so
    every parameter's range counts alike) to their values in the graph it is made from, summed: a
    term of every gradient stage's objective.

    Why (issue 13, item 5): where the pattern found is wrong, the real generators' objective itself
    is lower with more speckle (Stage III turned the white-noise blends back up on the turned
    red_brick target even with them held in Stage II; docs/RESULTS.md), so holding one stage cannot
    stop it; a prior makes every stage pay for the speckle it adds."""

    def __init__(self, theta: GraphParameters, nodes: list[str], weight: float):
        held = set(nodes)
        self.weight = weight
        self.columns = {group: [j for j, r in enumerate(refs) if r.node in held]
                        for group, refs in (("g", theta.refs_g), ("f", theta.refs_f))}
        self.defaults = {"g": theta.theta_g.detach()[..., self.columns["g"]].clone(),
                         "f": theta.theta_f.detach()[..., self.columns["f"]].clone()}

    def __call__(self, theta: GraphParameters) -> torch.Tensor:
        """The term for θ ([] or [B], as θ is one parameter set or a batch)."""
        out = 0.0
        for group, t in (("g", theta.theta_g), ("f", theta.theta_f)):
            out = out + ((t[..., self.columns[group]] - self.defaults[group]) ** 2).sum(-1)
        return self.weight * torch.as_tensor(out, dtype=theta.theta_f.dtype, device=theta.theta_f.device)
