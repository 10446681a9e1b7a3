"""Nodes that read a height map: normal map, emboss, ambient occlusion.

Slopes are measured per pixel with wrap-around central differences and rescaled to the 256-px
reference, so a node's look does not change with the resolution.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..errors import ParamError
from ..params import ParamSpace
from .blur import REFERENCE_RES, box_blur_px
from .registry import FilterDef, choice_param, float_param, register
from .sampling import central_gradient
from .tensors import Scalar, luminance, per_sample

CONVENTIONS = ("directx", "opengl")


def _reference_slopes(height: Tensor, intensity: Scalar) -> tuple[Tensor, Tensor]:
    """Height change per reference pixel along x (columns) and along the rows, times `intensity`."""
    dx, drow = central_gradient(luminance(height))
    k = per_sample(intensity, height) * (height.shape[-1] / REFERENCE_RES)
    return k * dx, k * drow


def normal(height: Tensor, intensity: Scalar = 1.0, convention: str = "directx") -> Tensor:
    """Tangent-space normal map in [0, 1] from a height map. OpenGL stores +y up (green rises towards
    the top of the image), DirectX stores it flipped, as the renderer's default expects."""
    if convention not in CONVENTIONS:
        raise ParamError(f"normal: convention '{convention}' is not one of {list(CONVENTIONS)}")
    sx, srow = _reference_slopes(height, intensity)
    ny = srow if convention == "opengl" else -srow
    n = torch.cat([-sx, ny, torch.ones_like(sx)], dim=1)
    return 0.5 * n / n.norm(dim=1, keepdim=True) + 0.5


def emboss(img: Tensor, height: Tensor, intensity: Scalar = 1.0, light_angle: Scalar = 0.125) -> Tensor:
    """Fake relief lighting: add the height's slope towards a light at `light_angle` (turns, 0 = from
    +x, 0.25 = from the top of the image) to the input, clamped to [0, 1]."""
    sx, srow = _reference_slopes(height, intensity)
    a = 2.0 * math.pi * per_sample(light_angle, img)
    return (img - sx * torch.cos(a) + srow * torch.sin(a)).clamp(0.0, 1.0)


def ambient_occlusion(height: Tensor, radius: Scalar = 8.0, intensity: Scalar = 2.0) -> Tensor:
    """Cheap height-based occlusion: 1 − intensity·(local mean − height), clamped to [0, 1], so
    points below their neighbourhood (radius in pixels at 256 px) darken."""
    h = luminance(height)
    mean = box_blur_px(h, per_sample(radius, h) * (h.shape[-1] / REFERENCE_RES))
    return (1.0 - per_sample(intensity, h) * (mean - h)).clamp(0.0, 1.0)


register(FilterDef(
    name="normal", inputs=("input",), optional=(),
    space=ParamSpace((
        float_param("intensity", 0.0, 50.0, 1.0, artist=(0.0, 10.0), doc="slope multiplier"),
        choice_param("convention", CONVENTIONS, "directx", doc="green channel orientation"),
    )),
    fn=lambda x, p, res: normal(x["input"], p["intensity"], CONVENTIONS[p["convention"]]),
    doc="normal map from a height map",
))

register(FilterDef(
    name="emboss", inputs=("input", "height"), optional=(),
    space=ParamSpace((
        float_param("intensity", 0.0, 50.0, 1.0, artist=(0.0, 10.0)),
        float_param("light_angle", 0.0, 1.0, 0.125, doc="turns"),
    )),
    fn=lambda x, p, res: emboss(x["input"], x["height"], p["intensity"], p["light_angle"]),
    doc="relief lighting of an image by a height map",
))

register(FilterDef(
    name="ambient_occlusion", inputs=("input",), optional=(),
    space=ParamSpace((
        float_param("radius", 0.0, 64.0, 8.0, artist=(1.0, 32.0), doc="pixels at 256 px"),
        float_param("intensity", 0.0, 16.0, 2.0, artist=(0.0, 8.0)),
    )),
    fn=lambda x, p, res: ambient_occlusion(x["input"], p["radius"], p["intensity"]),
    doc="occlusion from a height map",
))
