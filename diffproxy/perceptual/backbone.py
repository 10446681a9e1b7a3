"""The backbone contract: a frozen image → named feature maps extractor.

Every backbone (ImageNet VGG19, its random-weight fallback, the Gabor pyramid) takes [0, 1] images
with 1 or 3 channels, replicates gray to RGB and applies the ImageNet normalisation itself, so that
callers never need to know which one they hold. `.name` is recorded with every result, because a
loss value or an optimised graph means something different under each backbone.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Iterable

import torch
from torch import Tensor, nn

from ..errors import ImageError, ParamError
from .calibration import LayerScales, measure_layer_scales

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

# The layers every backbone must provide (the perceptual-loss defaults use them).
REQUIRED_LAYERS = ("relu1_1", "relu2_1", "relu3_1", "relu4_1", "relu5_1", "relu2_2", "relu3_2", "relu4_2")


class Backbone(nn.Module, ABC):
    """Frozen feature extractor: `forward(x[B, C, H, W] in [0, 1], C = 1 or 3) -> {layer: map}`."""

    def __init__(self, name: str, layers: Iterable[str]) -> None:
        super().__init__()
        self.name = name
        self.source = "built-in"  # or the weights file it was loaded from
        self.layers: tuple[str, ...] = tuple(layers)
        missing = [l for l in REQUIRED_LAYERS if l not in self.layers]
        if missing:
            raise ValueError(f"backbone '{name}' lacks the required layers {missing}")
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self._layer_scales: LayerScales | None = None

    def freeze(self) -> "Backbone":
        """No parameter is ever trained: gradients flow to the input only."""
        self.requires_grad_(False)
        return self.eval()

    def forward(self, x: Tensor, layers: Iterable[str] | None = None) -> dict[str, Tensor]:
        """Named activations of `x`; `layers` (default: all of `self.layers`) limits the work done."""
        wanted = self.check_layers(self.layers if layers is None else layers)
        return self.extract(self.normalise(x), wanted)

    def normalise(self, x: Tensor) -> Tensor:
        """[0, 1] gray or RGB, any float dtype → ImageNet-normalised RGB in the backbone's dtype."""
        if not isinstance(x, Tensor) or x.dim() != 4 or x.shape[1] not in (1, 3):
            shape = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
            raise ImageError(f"backbone '{self.name}' expects images [B, 1 or 3, H, W], got {shape}")
        if x.shape[1] == 1:
            x = x.expand(-1, 3, -1, -1)
        return (x.to(self.mean.dtype) - self.mean) / self.std

    def check_layers(self, layers: Iterable[str]) -> tuple[str, ...]:
        """The requested layer names, or a clear error naming the unknown one."""
        layers = tuple(layers)
        for layer in layers:
            if layer not in self.layers:
                raise ParamError(f"backbone '{self.name}' has no layer '{layer}'; known: {', '.join(self.layers)}")
        return layers

    def layer_scales(self) -> LayerScales:
        """Per-layer feature and Gram magnitudes on the calibration textures (computed once)."""
        if self._layer_scales is None:
            self._layer_scales = measure_layer_scales(self)
        return self._layer_scales

    @abstractmethod
    def extract(self, x: Tensor, layers: tuple[str, ...]) -> dict[str, Tensor]:
        """Activations of the already normalised RGB batch `x` for the validated `layers`."""
