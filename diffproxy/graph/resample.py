"""Resizing tileable images on the torus (a proxy's 256² output to the graph's resolution)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def resample_wrap(img: torch.Tensor, res: int) -> torch.Tensor:
    """Resize [B, C, H, H] to [B, C, res, res] without a seam.

    Whole-number reductions are box averages (exact area sampling). Everything else is bilinear
    on a circularly padded copy, after box-averaging any whole-number part of a reduction so that
    nothing aliases.
    """
    size = img.shape[-1]
    if size == res:
        return img
    if size > res:
        img = F.avg_pool2d(img, size // res)
        size = img.shape[-1]
        if size == res:
            return img
    padded = F.pad(img, (1, 1, 1, 1), mode="circular")
    # output pixel centres in input pixel units, shifted by the 1-px pad
    t = (torch.arange(res, device=img.device, dtype=img.dtype) + 0.5) * (size / res) + 0.5
    g = t / (size + 1) * 2.0 - 1.0                      # align_corners=True: -1, 1 = first, last padded centre
    gy, gx = torch.meshgrid(g, g, indexing="ij")
    grid = torch.stack((gx, gy), dim=-1).expand(img.shape[0], res, res, 2)
    return F.grid_sample(padded, grid, mode="bilinear", padding_mode="border", align_corners=True)
