"""The graph-optimisation losses, built once per run on one perceptual backbone.

Stage I/III: multi-scale Gram style loss. Stage II: feature + α·style. Both add γ·colour, the
distance of the per-channel Lab means and standard deviations (`colour_distance`), when the preset's
`colour_weight` γ is not 0. Init search: the feature loss between grayscale versions of render and
target. The same `MaterialLoss` scores every
method in the benchmarks, so numbers are comparable.
"""

from __future__ import annotations

from functools import cached_property

import torch

from ..colour import lab_moments
from ..perceptual import Backbone, PerceptualFeatures, PerceptualLoss

# Lab units per unit of the colour term: a ΔE of 25 in the mean (a clearly different colour) weighs
# as much as the feature or style distance between unrelated textures (≈ 1 by calibration).
LAB_SCALE = 25.0


def grayscale(img: torch.Tensor) -> torch.Tensor:
    """Rec. 709 luma of an sRGB image batch, kept as 1 channel."""
    if img.shape[1] == 1:
        return img
    w = torch.tensor([0.2126, 0.7152, 0.0722], dtype=img.dtype, device=img.device).view(1, 3, 1, 1)
    return (img * w).sum(1, keepdim=True)


def colour_distance(render: torch.Tensor, target_mean: torch.Tensor, target_std: torch.Tensor) -> torch.Tensor:
    """Per-sample L1 of the Lab means plus L1 of the Lab standard deviations, over `LAB_SCALE` [B].

    Why: a Gram of random-weight features barely constrains a texture's mean colour and contrast,
    so speckle of the wrong hues can average to the right grey; these low-frequency moments cannot.
    """
    mean, std = lab_moments(render)
    return ((mean - target_mean).abs().sum(1) + (std - target_std).abs().sum(1)) / LAB_SCALE


class MaterialLoss:
    """Feature and style distances of renders to one target, with target features cached.

    Why cached: a gradient step scores one render, so passing the target image would run the
    backbone on it as often as on the render (a third of a step's backbone work)."""

    def __init__(self, backbone: Backbone, target: torch.Tensor, res: int, scales: tuple[int, ...]):
        factors = tuple(s / res for s in scales)
        self.loss = PerceptualLoss(backbone, scales=factors)
        # The init search's score needs the feature layers only: the backbone stops at relu4_2
        # instead of relu5_1 (a quarter of its work), with the same weights and the same values.
        self.feature_loss = PerceptualLoss(backbone, style_layers=(), scales=factors)
        self.target = target
        self.target_gray = grayscale(target)
        self.target_lab_mean, self.target_lab_std = lab_moments(target)
        self.backbone_name = self.loss.backbone_name

    @cached_property
    def target_features(self) -> PerceptualFeatures:
        return self.loss.features(self.target)

    @cached_property
    def target_gray_features(self) -> PerceptualFeatures:
        return self.feature_loss.features(self.target_gray)

    def terms(self, render: torch.Tensor, reduction: str = "mean") -> dict[str, torch.Tensor]:
        """{"feature", "style", "colour"} of `render` [B,3,R,R] against the target."""
        terms = self.loss(render, self.target_features, reduction=reduction)
        colour = colour_distance(render, self.target_lab_mean, self.target_lab_std)
        return {**terms, "colour": colour.mean() if reduction == "mean" else colour}

    def gray_feature(self, render: torch.Tensor) -> torch.Tensor:
        """Per-sample feature loss on grayscale images [B] (the Stage II init search score)."""
        return self.feature_loss(grayscale(render), self.target_gray_features, reduction="none")["feature"]
