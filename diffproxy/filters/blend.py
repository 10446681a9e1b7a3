"""Blend: composite a foreground over a background, the most used node of real material graphs."""

from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor

from ..errors import ParamError
from ..params import ParamSpace
from .registry import FilterDef, choice_param, float_param, register
from .tensors import Scalar, luminance, match_channels, per_sample, safe_pow

DIVIDE_EPS = 1e-15


def _add_sub(fg: Tensor, bg: Tensor) -> Tensor:
    """Foreground above 0.5 lightens, below darkens; 0.5 is neutral."""
    return bg + 2.0 * fg - 1.0


def _overlay(fg: Tensor, bg: Tensor) -> Tensor:
    return torch.where(bg < 0.5, 2.0 * fg * bg, 1.0 - 2.0 * (1.0 - fg) * (1.0 - bg))


def _soft_light(fg: Tensor, bg: Tensor) -> Tensor:
    """The Photoshop soft light: a gentle overlay that never pushes a channel past 0 or 1."""
    dark = 2.0 * fg * bg + bg * bg * (1.0 - 2.0 * fg)
    light = 2.0 * bg * (1.0 - fg) + safe_pow(bg, 0.5) * (2.0 * fg - 1.0)
    return torch.where(fg < 0.5, dark, light)


MODES: dict[str, Callable[[Tensor, Tensor], Tensor]] = {
    "copy": lambda fg, bg: fg,
    "add": lambda fg, bg: fg + bg,
    "subtract": lambda fg, bg: bg - fg,
    "multiply": lambda fg, bg: fg * bg,
    "add_sub": _add_sub,
    "max": torch.maximum,
    "min": torch.minimum,
    "switch": lambda fg, bg: fg,
    "divide": lambda fg, bg: bg / (fg + DIVIDE_EPS),
    "overlay": _overlay,
    "screen": lambda fg, bg: 1.0 - (1.0 - fg) * (1.0 - bg),
    "soft_light": _soft_light,
}


def blend(foreground: Tensor, background: Tensor, mode: str = "copy", opacity: Scalar = 1.0,
          mask: Tensor | None = None) -> Tensor:
    """Blend `foreground` over `background`: lerp(background, mode(fg, bg), opacity · mask), clamped
    to [0, 1]. `switch` ignores the mask (a plain opacity switch between the two inputs). A colour
    mask is converted to gray; gray images broadcast to colour."""
    if mode not in MODES:
        raise ParamError(f"blend: mode '{mode}' is not one of {list(MODES)}")
    fg, bg = match_channels(foreground, background)
    weight = per_sample(opacity, bg).clamp(0.0, 1.0)
    if mask is not None and mode != "switch":
        weight = weight * luminance(mask)
    return torch.lerp(bg, MODES[mode](fg, bg), weight).clamp(0.0, 1.0)


BLEND = register(FilterDef(
    name="blend",
    inputs=("foreground", "background"),
    optional=("mask",),
    space=ParamSpace((
        choice_param("mode", tuple(MODES), "copy", doc="how foreground and background combine"),
        float_param("opacity", 0.0, 1.0, 1.0, doc="weight of the blended result"),
    )),
    fn=lambda x, p, res: blend(x["foreground"], x["background"], tuple(MODES)[p["mode"]], p["opacity"],
                               x.get("mask")),
    doc="composite foreground over background with one of 12 modes, an opacity and an optional mask",
))
