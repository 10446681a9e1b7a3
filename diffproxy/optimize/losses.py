"""The graph-optimisation losses, built once per run on one perceptual backbone.

Stage I/III: multi-scale Gram style loss. Stage II: feature + α·style. Init search: the feature
loss between grayscale versions of render and target. The same `MaterialLoss` scores every
method in the benchmarks, so numbers are comparable.
"""

from __future__ import annotations

import torch

from ..perceptual import Backbone, PerceptualLoss


def grayscale(img: torch.Tensor) -> torch.Tensor:
    """Rec. 709 luma of an sRGB image batch, kept as 1 channel."""
    if img.shape[1] == 1:
        return img
    w = torch.tensor([0.2126, 0.7152, 0.0722], dtype=img.dtype, device=img.device).view(1, 3, 1, 1)
    return (img * w).sum(1, keepdim=True)


class MaterialLoss:
    """Feature and style distances of renders to one target, with target features cached."""

    def __init__(self, backbone: Backbone, target: torch.Tensor, res: int, scales: tuple[int, ...]):
        factors = tuple(s / res for s in scales)
        self.loss = PerceptualLoss(backbone, scales=factors)
        self.target = target
        self.target_gray = grayscale(target)
        self.backbone_name = self.loss.backbone_name

    def terms(self, render: torch.Tensor, reduction: str = "mean") -> dict[str, torch.Tensor]:
        """{"feature", "style"} of `render` [B,3,R,R] against the target."""
        return self.loss(render, self.target, reduction=reduction)

    def gray_feature(self, render: torch.Tensor) -> torch.Tensor:
        """Per-sample feature loss on grayscale images [B] (the Stage II init search score)."""
        return self.loss(grayscale(render), self.target_gray, reduction="none")["feature"]
