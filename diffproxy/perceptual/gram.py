"""Gram matrices: the second-order feature statistics of the style loss (Gatys et al. 2015)."""

from __future__ import annotations

from torch import Tensor


def gram(f: Tensor) -> Tensor:
    """F·Fᵀ/(H·W) for f [B, C, H, W] → [B, C, C]; divided by the spatial size only, not by C."""
    b, c, h, w = f.shape
    flat = f.reshape(b, c, h * w)
    return flat @ flat.transpose(1, 2) / (h * w)
