"""sRGB → CIE L*a*b* (D65) in torch, differentiable: the one colour space the colour loss and the
photo judge share, so that "the same colour" means the same thing to both."""

from __future__ import annotations

import torch
from torch import Tensor

from .errors import ImageError

# sRGB (linear) → XYZ, D65 white (IEC 61966-2-1), and the D65 white point that Lab is relative to.
_SRGB_TO_XYZ = ((0.4124564, 0.3575761, 0.1804375),
                (0.2126729, 0.7151522, 0.0721750),
                (0.0193339, 0.1191920, 0.9503041))
_D65_WHITE = (0.95047, 1.0, 1.08883)
_EPSILON = (6.0 / 29.0) ** 3     # CIE's ε: below it, f(t) is linear
_KAPPA_SLOPE = (29.0 / 6.0) ** 2 / 3.0


def srgb_to_linear(img: Tensor) -> Tensor:
    """The sRGB EOTF (IEC 61966-2-1), elementwise on values in [0, 1]."""
    img = img.clamp(0.0, 1.0)
    return torch.where(img <= 0.04045, img / 12.92, ((img + 0.055) / 1.055).clamp_min(1e-12) ** 2.4)


def _lab_f(t: Tensor) -> Tensor:
    return torch.where(t > _EPSILON, t.clamp_min(_EPSILON) ** (1.0 / 3.0), _KAPPA_SLOPE * t + 4.0 / 29.0)


def srgb_to_lab(img: Tensor) -> Tensor:
    """sRGB [B, 3|1, H, W] in [0, 1] → Lab [B, 3, H, W] (L in [0, 100]); one channel is grey."""
    if img.ndim != 4 or img.shape[1] not in (1, 3):
        raise ImageError(f"srgb_to_lab expects [B, 3|1, H, W], got {tuple(img.shape)}")
    rgb = srgb_to_linear(img.expand(-1, 3, -1, -1))
    m = torch.tensor(_SRGB_TO_XYZ, dtype=img.dtype, device=img.device)
    white = torch.tensor(_D65_WHITE, dtype=img.dtype, device=img.device).view(1, 3, 1, 1)
    xyz = torch.einsum("ij,bjhw->bihw", m, rgb) / white
    fx, fy, fz = _lab_f(xyz).unbind(1)
    return torch.stack([116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)], dim=1)


def lab_moments(img: Tensor) -> tuple[Tensor, Tensor]:
    """Per-channel Lab mean and standard deviation of an sRGB batch: ([B, 3], [B, 3]).

    The variance gets 1e-6 before the square root so that a flat image has a finite gradient."""
    lab = srgb_to_lab(img).flatten(2)
    return lab.mean(-1), (lab.var(-1, correction=0) + 1e-6).sqrt()
