"""Box blur with a continuous radius, and sharpen.

The blur's end taps carry the fractional part of the radius, so the kernel, and the image, are
piecewise linear in the radius: an optimiser can move it, unlike an integer kernel size.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..params import ParamSpace
from .registry import FilterDef, float_param, register
from .sampling import conv_separable_wrapped, conv_wrapped
from .tensors import Scalar, per_sample

REFERENCE_RES = 256


def box_taps(radius: Tensor, half_width: int) -> Tensor:
    """Normalised 1-D box kernels [B, 2·half_width + 1] for radii [B] (in pixels): weight 1 inside
    the radius, the fractional part of the radius on the next tap out, 0 beyond."""
    i = torch.arange(-half_width, half_width + 1, dtype=radius.dtype, device=radius.device)
    w = (radius[:, None] + 1.0 - i.abs()).clamp(0.0, 1.0)
    return w / w.sum(dim=1, keepdim=True)


def box_blur_px(img: Tensor, radius_px: Scalar) -> Tensor:
    """Separable circular box blur of radius `radius_px` pixels (float or [] / [B] tensor). Radii are
    capped at half the image, where the blur is already (nearly) the image mean."""
    cap = (min(img.shape[-2:]) - 1) / 2
    r = per_sample(radius_px, img).reshape(-1).clamp(0.0, cap)
    half = math.ceil(float(r.detach().max()))
    if half == 0:
        return img
    return conv_separable_wrapped(img, box_taps(r, half))


def blur(img: Tensor, intensity: Scalar = 1.0) -> Tensor:
    """Box blur of radius `intensity` pixels at the 256-px reference (scaled with the image size)."""
    return box_blur_px(img, per_sample(intensity, img) * (img.shape[-1] / REFERENCE_RES))


def sharpen(img: Tensor, intensity: Scalar = 1.0) -> Tensor:
    """Unsharp masking with the 4-neighbour Laplacian: x + intensity·(x − mean of the 4 neighbours)."""
    k = torch.tensor([[0.0, -0.25, 0.0], [-0.25, 1.0, -0.25], [0.0, -0.25, 0.0]], dtype=img.dtype,
                     device=img.device)
    return (img + per_sample(intensity, img) * conv_wrapped(img, k)).clamp(0.0, 1.0)


register(FilterDef(
    name="blur", inputs=("input",), optional=(),
    space=ParamSpace((float_param("intensity", 0.0, 64.0, 1.0, artist=(0.0, 16.0),
                                  doc="box radius in pixels at 256 px"),)),
    fn=lambda x, p, res: blur(x["input"], p["intensity"]),
    doc="box blur with a continuous radius",
))

register(FilterDef(
    name="sharpen", inputs=("input",), optional=(),
    space=ParamSpace((float_param("intensity", 0.0, 10.0, 1.0, artist=(0.0, 3.0)),)),
    fn=lambda x, p, res: sharpen(x["input"], p["intensity"]),
    doc="Laplacian unsharp mask",
))
