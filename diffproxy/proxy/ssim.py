"""Structural similarity (Wang et al. 2004) in torch, for proxy fidelity reports.

Gaussian window (11 taps, σ = 1.5), C1 = (0.01·L)², C2 = (0.03·L)² with data range L = 1, averaged
over the valid region: the usual definition, and what scikit-image computes with
`gaussian_weights=True, sigma=1.5, use_sample_covariance=False`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def _gaussian_window(size: int, sigma: float, like: Tensor) -> Tensor:
    t = torch.arange(size, dtype=like.dtype, device=like.device) - (size - 1) / 2
    g = torch.exp(-t.square() / (2 * sigma ** 2))
    return g / g.sum()


def ssim(x: Tensor, y: Tensor, window: int = 11, sigma: float = 1.5, data_range: float = 1.0) -> Tensor:
    """Per-image SSIM of two [B, C, H, W] batches in [0, data_range] → [B] (mean over channels)."""
    if x.shape != y.shape or x.ndim != 4:
        raise ValueError(f"ssim expects two equal [B, C, H, W] shapes, got {list(x.shape)} and {list(y.shape)}")
    window = min(window, x.shape[-1], x.shape[-2])
    window -= 1 - window % 2  # odd
    g = _gaussian_window(window, sigma, x)
    c = x.shape[1]

    def blur(t: Tensor) -> Tensor:
        t = F.conv2d(t, g.view(1, 1, 1, -1).expand(c, 1, 1, window), groups=c)
        return F.conv2d(t, g.view(1, 1, -1, 1).expand(c, 1, window, 1), groups=c)

    mx, my = blur(x), blur(y)
    vx, vy, cxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    return s.mean(dim=(1, 2, 3))
