"""`load_backbone`: a name (and optionally a weights file) → a ready, frozen backbone."""

from __future__ import annotations

import os
import sys

import torch

from ..errors import CheckpointError, ParamError
from .backbone import Backbone
from .fallback import FALLBACK, FALLBACK_PATTERNS, build_fallback
from .vgg19 import VGG19Backbone
from .weights import ENV_VAR, download_weights, hub_cache_path, locate_weights, read_state_dict, vgg19_trunk_state

IMAGENET_POOLING = {"vgg19-imagenet": "max", "vgg19-imagenet-avgpool": "avg"}


def is_fallback(name: str) -> bool:
    """Whether the backbone called `name` is an offline fallback rather than the ImageNet VGG19."""
    return name not in IMAGENET_POOLING


def fallback_note(name: str) -> str:
    """The one sentence reports and the command line show when a fallback backbone was used."""
    return (f"the perceptual losses used '{name}', an offline fallback backbone, not the paper's ImageNet "
            f"VGG19 (its weights vgg19-dcbb9e9d.pth were not found: set ${ENV_VAR}); its losses are not "
            f"comparable with ImageNet-VGG runs (docs/perceptual_fallback.md)")


def _imagenet_state(weights: str | os.PathLike | None) -> tuple[dict, str] | None:
    """(checked trunk state, where it came from), or None when nothing is found or downloadable."""
    path = locate_weights(weights)
    if path is not None:
        return vgg19_trunk_state(read_state_dict(path), f"'{path}'"), str(path)
    state = download_weights()
    if state is None:
        return None
    return vgg19_trunk_state(state, "the downloaded VGG19 weights"), str(hub_cache_path())


def imagenet_vgg19(state: dict, source: str, pooling: str = "max") -> VGG19Backbone:
    """A VGG19 backbone holding the given torchvision-format trunk weights."""
    name = "vgg19-imagenet" if pooling == "max" else "vgg19-imagenet-avgpool"
    backbone = VGG19Backbone(name, pooling)
    backbone.load_state_dict(state)
    backbone.source = source
    return backbone.freeze()


def load_backbone(name: str = "auto", weights: str | os.PathLike | None = None,
                  device: str | torch.device = "cpu") -> Backbone:
    """The backbone called `name`, on `device`.

    "auto": the ImageNet VGG19 when its weights are found (the `weights` path, $DIFFPROXY_VGG19_WEIGHTS,
    the torch hub cache) or can be downloaded, else the measured offline fallback (`FALLBACK`).
    "vgg19-imagenet" / "vgg19-imagenet-avgpool": those weights or a `CheckpointError`. "fallback"
    or any fallback name ("vgg19-random-avgpool-seed0", "gabor-pyramid", …) builds that fallback.
    """
    if name == "auto" or name in IMAGENET_POOLING:
        found = _imagenet_state(weights)
        if found is not None:
            return imagenet_vgg19(*found, pooling=IMAGENET_POOLING.get(name, "max")).to(device)
        if name != "auto":
            raise CheckpointError(
                f"no VGG19 ImageNet weights for '{name}': pass weights=PATH, set ${ENV_VAR}, or put "
                f"vgg19-dcbb9e9d.pth in {hub_cache_path().parent} (downloading it failed: offline?)")
        print(f"diffproxy: note: {fallback_note(FALLBACK)}", file=sys.stderr)
        return build_fallback(FALLBACK).to(device)
    if weights is not None:
        raise ParamError(f"a weights file applies to 'auto' and {sorted(IMAGENET_POOLING)} only, not to '{name}'")
    if name == "fallback":
        name = FALLBACK
    try:
        return build_fallback(name).to(device)
    except ParamError:
        raise ParamError(f"unknown backbone '{name}'; known: auto, fallback, {', '.join(IMAGENET_POOLING)}, "
                         f"{', '.join(FALLBACK_PATTERNS)}") from None
