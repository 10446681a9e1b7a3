"""A graph, a target and a loss: renders θ and scores it. Shared by every method."""

from __future__ import annotations

import numpy as np
import torch

from ..render import render_maps
from ..graph import Evaluator, Graph, GraphParameters, ProxyLoader
from ..graph.model import GeneratorMode
from ..perceptual import Backbone
from .losses import MaterialLoss
from .noise_hold import NoisePrior, noise_fed_nodes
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
        w = preset.noise_prior_weight      # made from the graph as the run starts: the artist's values
        self.noise_prior = NoisePrior(self.evaluator.parameters(), noise_fed_nodes(graph), w) if w > 0 else None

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

    def render_scored_at(self, theta: GraphParameters | None, res: int | None, supersample: bool = False,
                         drawn_at: int | None = None) -> torch.Tensor:
        """The render that `loss_at(res)` scores: drawn at that resolution or, with `supersample`, at
        `drawn_at` (None: the preset's) and area-averaged down as that loss's target was (either way
        through `render`, so the preset's own `supersample` factor applies on top). Why supersample:
        a count finer than the coarse grid aliases when drawn there (the wide count scan at 32²
        ranked 16 × 17 bricks first for a 5 × 14 target), while the render costs a thirtieth of its
        perceptual loss at 64², so the coarse loss keeps nearly all its saving (measured: 0.03 s
        render against 0.78 s loss per 64² image; 0.20 s loss at 32²)."""
        _, r = self.loss_at(res)
        if not supersample or r == self.preset.res:
            return self.render(theta, r)
        image = self.render(theta, drawn_at)
        return image if image.shape[-1] == r else torch.nn.functional.interpolate(image, size=(r, r), mode="area")

    def render(self, theta: GraphParameters | None = None, res: int | None = None) -> torch.Tensor:
        """The flash-lit render [B, 3, R, R] at `res` (default: the preset's), made at the preset's
        `supersample` × `res` and area-averaged down.

        Why: a photo target is its pixels' average of finer detail. Rendered at `res` itself, a graph
        cannot average anything away, and per-pixel noise (a white-noise node into the height or the
        albedo) stands in for the photo's unresolved detail: on the brick photo at 64² the loss is
        lowest with the speckle's opacity 2.5× the artist's, while rendered finer and averaged it
        is lowest at none, as the held-out judge and ΔE at 128² say. Off by default (`supersample` 1): on
        whole runs Stage II still raised the speckle where the pattern it had found was wrong
        (docs/RESULTS.md)."""
        res = res or self.preset.res
        s = self.preset.supersample
        image = render_maps(self.evaluator.maps(theta, res * s), self.graph.normal_convention)
        return image if s == 1 else torch.nn.functional.interpolate(image, size=(res, res), mode="area")

    def score(self, theta: GraphParameters | None = None) -> dict[str, float]:
        """The fixed report loss of the current graph (real or proxy, as its modes say): feature and style."""
        with torch.no_grad():
            t = self.loss.terms(self.render(theta))
        return {k: float(v) for k, v in t.items()}

    def global_total(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        """Stage II's objective (also the discrete searches'): feature + α·style + γ·colour."""
        p = self.preset
        return terms["feature"] + p.style_weight * terms["style"] + p.colour_weight * terms["colour"]

    def objective(self, theta: GraphParameters, res: int | None = None, supersample: bool = False,
                  drawn_at: int | None = None) -> np.ndarray:
        """Stage II's loss for a batch of parameter sets (no gradients), one value per row, at `res`
        (None: the preset's resolution and scales; `supersample`: drawn at `drawn_at`, None: the
        preset's resolution, and area-averaged down, see `render_scored_at`)."""
        loss, _ = self.loss_at(res)
        with torch.no_grad():
            t = loss.terms(self.render_scored_at(theta, res, supersample, drawn_at), reduction="none")
        return self.global_total(t).cpu().numpy()

    def style_loss(self, theta: GraphParameters) -> dict[str, torch.Tensor]:
        """Stages I and III: the multi-scale Gram loss + γ·colour (+ the noise prior)."""
        t = self.loss.terms(self.render(theta))
        return self._with_prior(t["style"] + self.preset.colour_weight * t["colour"], t, theta)

    def global_loss(self, theta: GraphParameters) -> dict[str, torch.Tensor]:
        """Stage II: feature + α·style + γ·colour (+ the noise prior)."""
        t = self.loss.terms(self.render(theta))
        return self._with_prior(self.global_total(t), t, theta)

    def _with_prior(self, total: torch.Tensor, terms: dict[str, torch.Tensor], theta: GraphParameters
                    ) -> dict[str, torch.Tensor]:
        """A gradient stage's losses: `total` plus the preset's noise prior (`NoisePrior`), if any."""
        if self.noise_prior is None:
            return {"total": total, **terms}
        prior = self.noise_prior(theta)
        return {"total": total + prior, **terms, "noise_prior": prior}
