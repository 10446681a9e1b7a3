"""The one mask-fitting loss: perceptual feature + Gram terms against a binary target mask.

Every method minimises it (the proxy phase at the proxy's resolution, the real evaluations at the
working resolution), so final losses are comparable across methods. A mask is a texture whose
structure, not its exact placement, is what a fit should reproduce; the Gram (style) term scores
that, the feature term rewards aligned structure. IoU and the coverage error of the binary masks
are reported beside the loss, never optimised.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from ..proxy.evaluate import mask_iou

FEATURE_WEIGHT = 1.0  # the calibrated layer weights make each term ≈ 1 between unrelated textures
STYLE_WEIGHT = 1.0


def coverage_error(images: Tensor, target: Tensor) -> Tensor:
    """Per-sample |foreground fraction − the target's| [B] of the binary masks (`> 0.5`)."""
    return ((images > 0.5).flatten(1).float().mean(1) - (target > 0.5).flatten(1).float().mean(1)).abs()


class MaskLoss:
    """Feature + Gram distance of mask batches [B, 1, R, R] to one target [1, 1, R, R], target side cached."""

    def __init__(self, perceptual: nn.Module, target: Tensor, feature_weight: float = FEATURE_WEIGHT,
                 style_weight: float = STYLE_WEIGHT) -> None:
        self.perceptual, self.target = perceptual, target
        self.feature_weight, self.style_weight = feature_weight, style_weight
        with torch.no_grad():
            self.target_side = perceptual.features(target) if hasattr(perceptual, "features") else target

    def __call__(self, images: Tensor) -> Tensor:
        """Per-sample loss [B], differentiable in `images`."""
        p = self.perceptual(images, self.target_side, reduction="none")
        return self.feature_weight * p["feature"] + self.style_weight * p["style"]

    @torch.no_grad()
    def score(self, images: Tensor) -> dict[str, np.ndarray]:
        """{"loss", "iou", "coverage_error"} per sample, for the history and the result."""
        target = self.target.expand(len(images), -1, -1, -1)
        return {"loss": self(images).double().cpu().numpy(),
                "iou": mask_iou(images, target).double().cpu().numpy(),
                "coverage_error": coverage_error(images, target).double().cpu().numpy()}
