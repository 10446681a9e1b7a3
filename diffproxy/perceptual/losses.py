"""Perceptual feature and Gram style losses, multi-scale, per sample or averaged.

feature = Σ_l w_l · mean|φ_l(x) − φ_l(t)| over the feature layers, style = Σ_l v_l · mean|G_l(x) −
G_l(t)| over the style layers, each averaged over bilinear rescalings of both images (the paper's losses,
Hu et al. 2022, with MATch's multi-scale Gram term). Default weights come from the backbone's calibration (each layer
contributes comparably, each sum ≈ 1 between unrelated textures), so the same λ's mean the same
thing under the ImageNet weights and under an offline fallback.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..errors import ImageError, ParamError
from .backbone import Backbone
from .gram import gram

FEATURE_LAYERS = ("relu2_2", "relu3_2", "relu4_2")
STYLE_LAYERS = ("relu1_1", "relu2_1", "relu3_1", "relu4_1", "relu5_1")
REDUCTIONS = ("mean", "none")

Weights = Sequence[float] | Mapping[str, float] | None


@dataclass(frozen=True)
class PerceptualFeatures:
    """One image batch's feature maps and Grams, one dict per scale: compute a target once."""

    maps: tuple[dict[str, Tensor], ...]
    grams: tuple[dict[str, Tensor], ...]

    @property
    def batch(self) -> int:
        first = self.maps[0] or self.grams[0]
        return next(iter(first.values())).shape[0]


def _resize(x: Tensor, scale: float) -> Tensor:
    if scale == 1.0:
        return x
    return F.interpolate(x, scale_factor=scale, mode="bilinear", align_corners=False, antialias=scale < 1.0)


class PerceptualLoss(nn.Module):
    """Feature (L1 of maps) and style (L1 of Grams) losses through a frozen `Backbone`."""

    def __init__(self, backbone: Backbone, feature_layers: Sequence[str] = FEATURE_LAYERS,
                 style_layers: Sequence[str] = STYLE_LAYERS, feature_weights: Weights = None,
                 style_weights: Weights = None, scales: Sequence[float] = (1.0,)) -> None:
        super().__init__()
        self.backbone = backbone
        self.feature_layers = backbone.check_layers(feature_layers)
        self.style_layers = backbone.check_layers(style_layers)
        self.layers = tuple(dict.fromkeys(self.feature_layers + self.style_layers))
        if not self.layers:
            raise ParamError("a PerceptualLoss needs at least one feature or style layer")
        self.feature_weights = self._weights(feature_weights, self.feature_layers, "feature")
        self.style_weights = self._weights(style_weights, self.style_layers, "style")
        self.scales = tuple(float(s) for s in scales)
        if not self.scales or any(not 0.0 < s <= 1.0 for s in self.scales):
            raise ParamError(f"scales must be a non-empty list of factors in (0, 1], got {tuple(scales)}")

    @property
    def backbone_name(self) -> str:
        return self.backbone.name

    def _weights(self, given: Weights, layers: tuple[str, ...], kind: str) -> dict[str, float]:
        """Explicit per-layer weights (sequence in layer order, or mapping), else calibrated ones."""
        if given is None:
            if not layers:
                return {}
            measured = getattr(self.backbone.layer_scales(), kind)
            return {l: 1.0 / (len(layers) * max(measured[l], 1e-12)) for l in layers}
        if isinstance(given, Mapping):
            if set(given) != set(layers):
                raise ParamError(f"{kind}_weights must name exactly the layers {layers}, got {tuple(given)}")
            return {l: float(given[l]) for l in layers}
        given = tuple(float(w) for w in given)
        if len(given) != len(layers):
            raise ParamError(f"{kind}_weights has {len(given)} entries for {len(layers)} layers {layers}")
        return dict(zip(layers, given))

    def features(self, x: Tensor, detach: bool = True) -> PerceptualFeatures:
        """Maps of the feature layers and Grams of the style layers at every scale."""
        maps, grams = [], []
        for scale in self.scales:
            with torch.set_grad_enabled(torch.is_grad_enabled() and not detach):
                f = self.backbone(_resize(x, scale), self.layers)
            maps.append({l: f[l] for l in self.feature_layers})
            grams.append({l: gram(f[l]) for l in self.style_layers})
        return PerceptualFeatures(tuple(maps), tuple(grams))

    def forward(self, x: Tensor, target: Tensor | PerceptualFeatures,
                reduction: str = "mean") -> dict[str, Tensor]:
        """{"feature", "style"}: scalars for "mean", per-sample [B] for "none".

        `target` (an image batch or `features(target)`) is detached and may have batch 1.
        """
        if reduction not in REDUCTIONS:
            raise ParamError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}")
        t = target if isinstance(target, PerceptualFeatures) else self.features(target)
        if len(t.maps) != len(self.scales):
            raise ParamError(f"target features have {len(t.maps)} scales, this loss uses {len(self.scales)}")
        if t.batch not in (1, x.shape[0]):
            raise ImageError(f"target batch {t.batch} matches neither 1 nor the input batch {x.shape[0]}")
        mine = self.features(x, detach=False)
        feature = x.new_zeros(x.shape[0])
        style = x.new_zeros(x.shape[0])
        for xm, tm, xg, tg in zip(mine.maps, t.maps, mine.grams, t.grams):
            for layer, w in self.feature_weights.items():
                if xm[layer].shape[-2:] != tm[layer].shape[-2:]:
                    raise ImageError(f"the feature loss compares aligned maps: input {tuple(x.shape[-2:])} and "
                                     f"target give '{layer}' of {tuple(xm[layer].shape[-2:])} vs "
                                     f"{tuple(tm[layer].shape[-2:])}")
                feature = feature + w * (xm[layer] - tm[layer]).abs().mean(dim=(1, 2, 3))
            for layer, w in self.style_weights.items():
                style = style + w * (xg[layer] - tg[layer]).abs().mean(dim=(1, 2))
        losses = {"feature": feature / len(self.scales), "style": style / len(self.scales)}
        return {k: v.mean() for k, v in losses.items()} if reduction == "mean" else losses
