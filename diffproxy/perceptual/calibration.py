"""Calibration textures and the per-layer magnitudes measured on them.

Feature maps and Gram matrices of different layers (and of different backbones) differ in size by
orders of magnitude. Instead of hand-tuned constants per weight set, the default loss weights are
derived from one fixed, seeded set of synthetic textures: each layer's weight is the inverse of its
typical distance between two unrelated textures, so every layer contributes comparably and the
summed feature and style terms are each ≈ 1 for unrelated images, whatever the backbone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from .gram import gram

if TYPE_CHECKING:
    from .backbone import Backbone

CALIBRATION_COUNT = 8
CALIBRATION_RES = 128
CALIBRATION_SEED = 20220701


def calibration_images(n: int = CALIBRATION_COUNT, res: int = CALIBRATION_RES,
                       seed: int = CALIBRATION_SEED) -> Tensor:
    """`n` seeded 1/f^β textures [n, 3, res, res] in [0, 1]: gray and colour, soft and mask-like.

    β runs from 1 (rough) to 2.5 (smooth); every second image is pushed through a steep sigmoid
    so that binary masks, the generators' typical output, are represented.
    """
    g = torch.Generator().manual_seed(seed)
    freq = torch.fft.fftfreq(res, dtype=torch.float64)
    radius = torch.sqrt(freq[:, None] ** 2 + freq[None, :] ** 2)
    radius[0, 0] = float("inf")
    images = []
    for i in range(n):
        beta = 1.0 + 1.5 * i / max(n - 1, 1)
        channels = 3 if i % 4 >= 2 else 1
        spectrum = torch.complex(torch.randn(channels, res, res, generator=g, dtype=torch.float64),
                                 torch.randn(channels, res, res, generator=g, dtype=torch.float64))
        field = torch.fft.ifft2(spectrum / radius**beta).real
        field = (field - field.mean()) / field.std()
        img = torch.sigmoid(4.0 * field) if i % 2 else (0.5 + 0.2 * field).clamp(0.0, 1.0)
        images.append(img.expand(3, -1, -1))
    return torch.stack(images).float()


@dataclass(frozen=True)
class LayerScales:
    """Mean L1 distance between unrelated calibration textures, per layer."""

    feature: dict[str, float]   # of the feature maps
    style: dict[str, float]     # of the Gram matrices


@torch.no_grad()
def measure_layer_scales(backbone: "Backbone") -> LayerScales:
    """Distances between calibration images i and i+1 (cyclically), averaged, for every layer."""
    device = next((b.device for b in backbone.buffers()), torch.device("cpu"))
    images = calibration_images().to(device)
    feats = backbone(images)
    feature, style = {}, {}
    for layer, f in feats.items():
        other = f.roll(1, dims=0)
        feature[layer] = float((f - other).abs().mean())
        g = gram(f)
        style[layer] = float((g - g.roll(1, dims=0)).abs().mean())
    return LayerScales(feature, style)
