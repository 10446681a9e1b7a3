"""Offline fallbacks for the ImageNet VGG19: backbones that need no downloaded weights.

Candidates (compared by benchmarks/perceptual_fallback.py, reasoning in docs/perceptual_fallback.md):

- `vgg19-random-{avg|max}pool-seed{N}`: the VGG19 trunk with seeded Kaiming-normal weights, zero
  biases, and each layer rescaled so its ReLU output has unit RMS on the calibration textures
  (Gram magnitudes stay comparable across depth). Random deep networks are known to carry usable
  texture statistics (Ustyuzhaninov et al. 2017; He et al. 2016), best with average pooling.
- `gabor-pyramid`: a five-octave pyramid of oriented Gabor responses (`gabor.py`).

`FALLBACK` is the one the experiment chose (success 0.79 against 0.65 for max pooling and 0.42
for the Gabor pyramid over 52 recoveries); `load_backbone("auto")` returns it when offline.
"""

from __future__ import annotations

import math
import re

import torch
from torch import nn

from ..errors import ParamError
from .backbone import Backbone
from .calibration import calibration_images
from .gabor import GaborPyramid
from .vgg19 import VGG19Backbone

FALLBACK = "vgg19-random-avgpool-seed0"

_RANDOM_VGG19 = re.compile(r"vgg19-random-(avg|max)pool-seed(\d+)")
FALLBACK_PATTERNS = ("vgg19-random-avgpool-seed<N>", "vgg19-random-maxpool-seed<N>", GaborPyramid.NAME)


def random_vgg19(seed: int = 0, pooling: str = "avg") -> VGG19Backbone:
    """A seeded random-weight VGG19, activation-normalised layer by layer (deterministic)."""
    backbone = VGG19Backbone(f"vgg19-random-{pooling}pool-seed{seed}", pooling)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for module in backbone.features:
            if isinstance(module, nn.Conv2d):
                fan_in = module.in_channels * module.kernel_size[0] * module.kernel_size[1]
                module.weight.copy_(torch.randn(module.weight.shape, generator=g) * math.sqrt(2.0 / fan_in))
                module.bias.zero_()
        _unit_rms_activations(backbone)
    return backbone.freeze()


@torch.no_grad()
def _unit_rms_activations(backbone: VGG19Backbone) -> None:
    """Rescale each conv so its ReLU output has unit RMS on the calibration textures.

    With zero biases every layer is positively homogeneous, so dividing a conv's weights by the
    RMS of its output rescales exactly that layer and everything after it by the same factor.
    """
    x = backbone.normalise(calibration_images())
    conv = None
    for module in backbone.features:
        x = module(x)
        if isinstance(module, nn.Conv2d):
            conv = module
        elif isinstance(module, nn.ReLU):
            rms = x.square().mean().sqrt().clamp_min(1e-12)
            conv.weight.div_(rms)
            x = x / rms


def build_fallback(name: str) -> Backbone:
    """The fallback backbone called `name`, or a `ParamError` listing the known names."""
    match = _RANDOM_VGG19.fullmatch(name)
    if match:
        return random_vgg19(int(match.group(2)), match.group(1))
    if name == GaborPyramid.NAME:
        return GaborPyramid().freeze()
    raise ParamError(f"unknown fallback backbone '{name}'; known: {', '.join(FALLBACK_PATTERNS)}")
