"""A graph, a target and a loss: renders θ and scores it. Shared by every method."""

from __future__ import annotations

import torch

from ..render import render_maps
from ..graph import Evaluator, Graph, GraphParameters, ProxyLoader
from ..graph.model import GeneratorMode
from ..perceptual import Backbone
from .losses import MaterialLoss
from .presets import OptimizePreset


class Problem:
    """Everything a method needs to evaluate a parameter set: the evaluator, the renderer, the loss."""

    def __init__(self, graph: Graph, target: torch.Tensor, preset: OptimizePreset, backbone: Backbone,
                 device: torch.device | str = "cpu", proxy_loader: ProxyLoader | None = None):
        self.graph = graph
        self.preset = preset
        self.device = torch.device(device)
        self.evaluator = Evaluator(graph, proxy_loader=proxy_loader, device=self.device)
        self.loss = MaterialLoss(backbone.to(self.device), target.to(self.device), preset.res, preset.scales)
        self._backbone = backbone
        self._coarse: dict[int, MaterialLoss] = {}

    def exact_nodes(self) -> frozenset[str]:
        """The generator nodes whose generator has an exact differentiable version."""
        return frozenset(nid for nid in self.graph.generator_nodes() if self.graph.nodes[nid].definition.has_torch)

    def set_generator_mode(self, mode: GeneratorMode) -> None:
        """Every generator node to `mode`; for "exact", the nodes without an exact version run real."""
        if mode != "exact":
            self.graph.set_all_modes(mode)
            return
        exact = self.exact_nodes()
        for nid in self.graph.generator_nodes():
            self.graph.set_mode(nid, "exact" if nid in exact else "real")

    def loss_at(self, res: int | None) -> tuple[MaterialLoss, int]:
        """The loss at `res` (one scale, target area-averaged down) and that resolution; the run's own
        loss for None or the preset's resolution. Why: a discrete scan renders hundreds of candidates,
        and ranking counts needs far fewer pixels than fitting the filters does."""
        if res is None or res >= self.preset.res:
            return self.loss, self.preset.res
        if res not in self._coarse:
            small = torch.nn.functional.interpolate(self.loss.target, size=(res, res), mode="area")
            self._coarse[res] = MaterialLoss(self._backbone, small, res, (res,))
        return self._coarse[res], res

    def render(self, theta: GraphParameters | None = None, res: int | None = None) -> torch.Tensor:
        """The flash-lit render [B, 3, R, R] at `res` (default: the preset's)."""
        maps = self.evaluator.maps(theta, res or self.preset.res)
        return render_maps(maps, self.graph.normal_convention)

    def score(self, theta: GraphParameters | None = None) -> dict[str, float]:
        """The fixed report loss of the current graph (real or proxy, as its modes say): feature and style."""
        with torch.no_grad():
            t = self.loss.terms(self.render(theta))
        return {k: float(v) for k, v in t.items()}

    def global_total(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        """Stage II's objective (also the discrete searches'): feature + α·style + γ·colour."""
        p = self.preset
        return terms["feature"] + p.style_weight * terms["style"] + p.colour_weight * terms["colour"]

    def style_loss(self, theta: GraphParameters) -> dict[str, torch.Tensor]:
        """Stages I and III: the multi-scale Gram loss + γ·colour."""
        t = self.loss.terms(self.render(theta))
        return {"total": t["style"] + self.preset.colour_weight * t["colour"], **t}

    def global_loss(self, theta: GraphParameters) -> dict[str, torch.Tensor]:
        """Stage II: feature + α·style + γ·colour."""
        t = self.loss.terms(self.render(theta))
        return {"total": self.global_total(t), **t}
