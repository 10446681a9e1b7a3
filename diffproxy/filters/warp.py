"""Resampling nodes: warp along a map's gradient, directional warp, and the 2-D transform.

All read the input with wrap-around bilinear sampling, so outputs tile and gradients reach the
image, the displacement map and the float parameters.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..params import ParamSpace
from .blur import REFERENCE_RES, box_blur_px
from .registry import FilterDef, float_param, register
from .sampling import central_gradient, pixel_grid, sample_wrapped
from .tensors import Scalar, luminance, per_sample


def _resample(img: Tensor, x: Tensor, y: Tensor) -> Tensor:
    """`sample_wrapped` with [B, 1, H, W] coordinate maps."""
    return sample_wrapped(img, x[:, 0], y[:, 0])


def warp(img: Tensor, gradient: Tensor, intensity: Scalar = 1.0) -> Tensor:
    """Move the image along the slope of `gradient` (a gray map; colour is converted): a slope of 1
    (a rise of 1 across the whole image) moves content by `intensity` pixels at the 256-px reference,
    in any resolution."""
    h, w = img.shape[-2:]
    dx, dy = central_gradient(luminance(gradient))
    k = per_sample(intensity, img) * (w * w / REFERENCE_RES)  # per-pixel difference → reference pixels → pixels
    x, y = pixel_grid(h, w, img)
    return _resample(img, x[:, None] - k * dx, y[:, None] - k * dy)


def directional_warp(img: Tensor, displacement: Tensor, intensity: Scalar = 4.0, angle: Scalar = 0.0) -> Tensor:
    """Move content along the direction `angle` (turns; 0 = +x, 0.25 = down the rows) by
    displacement · `intensity` pixels at the 256-px reference."""
    h, w = img.shape[-2:]
    a = 2.0 * math.pi * per_sample(angle, img)
    d = luminance(displacement) * per_sample(intensity, img) * (w / REFERENCE_RES)
    x, y = pixel_grid(h, w, img)
    return _resample(img, x[:, None] - d * torch.cos(a), y[:, None] - d * torch.sin(a))


def transform_2d(img: Tensor, offset_x: Scalar = 0.0, offset_y: Scalar = 0.0, rotation: Scalar = 0.0,
                 scale_x: Scalar = 1.0, scale_y: Scalar = 1.0) -> Tensor:
    """Scale the pattern by (scale_x, scale_y) about the centre, rotate it by `rotation` turns, then
    shift it by the offset (fractions of the image). The output tiles for any offset, and exactly
    matches the torus for quarter turns and scales of 1/integer (repeats); other values wrap too.

    When the pattern shrinks (scale < 1) the input is first box-blurred by the minification, a
    differentiable stand-in for DiffMat's (non-differentiable) mip level, which stops aliasing.
    """
    h, w = img.shape[-2:]
    sx, sy = per_sample(scale_x, img), per_sample(scale_y, img)
    shrink = 1.0 / torch.minimum(sx.abs(), sy.abs()).clamp_min(1e-3)
    img = box_blur_px(img, ((shrink - 1.0) * 0.5).clamp_min(0.0).reshape(-1))
    a = 2.0 * math.pi * per_sample(rotation, img)
    cos, sin = torch.cos(a), torch.sin(a)
    x, y = pixel_grid(h, w, img)
    u = (x[:, None] + 0.5) / w - 0.5 - per_sample(offset_x, img)
    v = (y[:, None] + 0.5) / h - 0.5 - per_sample(offset_y, img)
    su, sv = (cos * u + sin * v) / sx, (cos * v - sin * u) / sy
    return _resample(img, (su + 0.5) * w - 0.5, (sv + 0.5) * h - 0.5)


register(FilterDef(
    name="warp", inputs=("input", "gradient"), optional=(),
    space=ParamSpace((float_param("intensity", 0.0, 64.0, 1.0, artist=(0.0, 8.0),
                                  doc="reference pixels moved per unit slope of the gradient map"),)),
    fn=lambda x, p, res: warp(x["input"], x["gradient"], p["intensity"]),
    doc="displace along the slope of a gray map",
))

register(FilterDef(
    name="directional_warp", inputs=("input", "displacement"), optional=(),
    space=ParamSpace((
        float_param("intensity", 0.0, 64.0, 4.0, artist=(0.0, 32.0),
                    doc="reference pixels moved where the displacement map is 1"),
        float_param("angle", 0.0, 1.0, 0.0, doc="direction in turns"),
    )),
    fn=lambda x, p, res: directional_warp(x["input"], x["displacement"], p["intensity"], p["angle"]),
    doc="displace along one direction by a gray map",
))

register(FilterDef(
    name="transform_2d", inputs=("input",), optional=(),
    space=ParamSpace((
        float_param("offset_x", -1.0, 1.0, 0.0, artist=(-0.5, 0.5), doc="fraction of the image"),
        float_param("offset_y", -1.0, 1.0, 0.0, artist=(-0.5, 0.5), doc="fraction of the image"),
        float_param("rotation", -1.0, 1.0, 0.0, artist=(-0.5, 0.5), doc="turns"),
        float_param("scale_x", 0.0625, 16.0, 1.0, artist=(0.25, 4.0), doc="pattern size factor"),
        float_param("scale_y", 0.0625, 16.0, 1.0, artist=(0.25, 4.0), doc="pattern size factor"),
    )),
    fn=lambda x, p, res: transform_2d(x["input"], p["offset_x"], p["offset_y"], p["rotation"],
                                      p["scale_x"], p["scale_y"]),
    doc="offset, rotation and scale with wrap-around sampling",
))
