"""The proxy's reconstruction loss: λ0·L1 + λ1·feature + λ2·style (paper: 1, 10, 1).

The perceptual terms come from `diffproxy.perceptual.PerceptualLoss` (its per-layer weights). On a
CPU they cost far more than the proxy itself, so they can be evaluated only every k-th step and on
resized images (`TrainConfig.perceptual_every`, `perceptual_res`; 0 turns them off).
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from .config import TrainConfig


class ReconstructionLoss(nn.Module):
    """Pixel L1 in [0, 1] units (half the public code's L1 in [−1, 1]) plus the weighted perceptual
    terms on the steps that use them."""

    def __init__(self, cfg: TrainConfig, perceptual: nn.Module | None) -> None:
        super().__init__()
        self.cfg = cfg
        self.perceptual = perceptual if cfg.perceptual_every > 0 else None

    def uses_perceptual(self, step: int) -> bool:
        return self.perceptual is not None and step % self.cfg.perceptual_every == 0

    def forward(self, fake: Tensor, real: Tensor, step: int) -> dict[str, Tensor]:
        terms = {"l1": (fake - real).abs().mean()}
        total = self.cfg.l1_weight * terms["l1"]
        if self.uses_perceptual(step):
            res = self.cfg.perceptual_res
            if res and res != fake.shape[-1]:
                fake = F.interpolate(fake, size=(res, res), mode="bilinear", align_corners=False, antialias=True)
                real = F.interpolate(real, size=(res, res), mode="bilinear", align_corners=False, antialias=True)
            p = self.perceptual(fake, real)
            terms["feature"], terms["style"] = p["feature"], p["style"]
            total = total + self.cfg.feature_weight * p["feature"] + self.cfg.style_weight * p["style"]
        terms["total"] = total
        return terms

