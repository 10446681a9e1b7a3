"""Per-pixel helpers shared by the nodes: per-sample parameters, gray/colour broadcasting, and the
few smooth or guarded functions (smoothstep, power) that keep gradients finite."""

from __future__ import annotations

import torch
from torch import Tensor

# Rec. 709 luma weights: the fixed gray conversion used wherever a node needs a single channel.
LUMA = (0.2126, 0.7152, 0.0722)

Scalar = float | Tensor


def per_sample(value: Scalar, like: Tensor) -> Tensor:
    """A parameter (float, [] or [B] tensor, or already [B, 1, 1, 1]) as a [B|1, 1, 1, 1] tensor in
    `like`'s dtype and device, so it broadcasts over an image batch."""
    t = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    if t.ndim > 1 and t.shape[1:] != (1,) * (t.ndim - 1):
        raise ValueError(f"a parameter must be a scalar or a [B] tensor, got shape {tuple(t.shape)}")
    return t.reshape(-1, 1, 1, 1)


def as_color(img: Tensor) -> Tensor:
    """Gray [B,1,H,W] → [B,3,H,W] by replication; colour passes through."""
    return img.expand(-1, 3, -1, -1) if img.shape[1] == 1 else img


def match_channels(*imgs: Tensor) -> tuple[Tensor, ...]:
    """Broadcast gray images to colour when any of `imgs` is colour."""
    if any(i.shape[1] == 3 for i in imgs):
        return tuple(as_color(i) for i in imgs)
    return imgs


def luminance(img: Tensor) -> Tensor:
    """Colour → gray with the Rec. 709 weights; gray passes through."""
    if img.shape[1] == 1:
        return img
    w = torch.tensor(LUMA, dtype=img.dtype, device=img.device).view(1, 3, 1, 1)
    return (img * w).sum(dim=1, keepdim=True)


def smoothstep(t: Tensor) -> Tensor:
    """3t² − 2t³ on t clamped to [0, 1]: a C¹ ramp."""
    t = t.clamp(0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def safe_pow(x: Tensor, exponent: Scalar) -> Tensor:
    """x^exponent for x ≥ 0 whose gradient stays finite at x = 0 (0 there instead of inf·0 = NaN)."""
    tiny = torch.finfo(x.dtype).tiny
    return torch.where(x > 0, x.clamp_min(tiny) ** exponent, torch.zeros_like(x))


def source_like(params: dict, names: tuple[str, ...] = ()) -> dict:
    """dtype/device keyword arguments for a node without inputs, taken from its float parameters."""
    for n in names:
        v = params.get(n)
        if isinstance(v, Tensor):
            return {"dtype": v.dtype, "device": v.device}
    return {"dtype": torch.get_default_dtype(), "device": None}
