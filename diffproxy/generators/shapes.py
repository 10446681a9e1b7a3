"""Closed-form tile shapes at tile-local coordinates g ∈ [−1, 1]² (0 outside), and edge-profile integrals.

Each formula takes numpy arrays or torch tensors alike, so a generator's numpy render and its
exact torch version share it.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
import torch


def inside(gx, gy):
    return array_module(gx).maximum(abs(gx), abs(gy)) <= 1.0  # one comparison: torch's are slow


def paraboloid(gx, gy):
    """max(0, 1 − ‖g‖²): a dome, the Tile Generator's Paraboloid pattern."""
    return lower_bound(1.0 - (gx * gx + gy * gy), 0.0)


def _cubic_band(a, var):
    """1 inside 1 − var, then a smooth cubic fall-off 0.25t³ − 0.75t + 0.5 to 0 at |g| = 1.

    The clipped t is −1 inside 1 − var, where the cubic is exactly 1, so no branch is needed."""
    var = lower_bound(var, 1e-6)
    t = ((a - (1.0 - var)) / (var / 2.0) - 1.0).clip(-1.0, 1.0)
    return (0.25 * t * t * t - 0.75 * t + 0.5) * (a <= 1.0)


def brick(gx, gy, var):
    """The Tile Generator's Brick pattern: a square with a bevel band of width `var` on each axis."""
    return _cubic_band(abs(gx), var) * _cubic_band(abs(gy), var)


def lower_bound(x, low: float):
    """max(x, low) for a number, a numpy array or a torch tensor alike (gradients pass above `low`)."""
    return x.clip(low, None) if hasattr(x, "clip") else max(x, low)


def ramp_integral(u, smoothness=0.0):
    """∫ ramp from −∞ to u, for the ramp rising from 0 at u = 0 to 1 at u = 1 (0 before, 1 after).

    The ramp is linear at smoothness 0 and a smoothstep at 1. Differences of this integral give
    the ramp box-filtered over a pixel footprint in closed form, which is exact anti-aliasing.
    `u` and `smoothness` may be numpy arrays or torch tensors: the exact torch generators share
    this formula, and it is differentiable in both.
    """
    c = u.clip(0.0, 1.0)
    linear = isinstance(smoothness, (int, float)) and not smoothness
    if linear and isinstance(c, torch.Tensor):
        return torch.addcmul(lower_bound(u - 1.0, 0.0), c, c, value=0.5)  # one pass fewer than numpy's
    area = c * c
    if linear:
        area = area * 0.5
    else:
        area = area * (0.5 + smoothness * (c - 0.5 * c * c - 0.5))
    return area + lower_bound(u - 1.0, 0.0)


def array_module(*values) -> ModuleType:
    """torch when any of `values` is a tensor, else numpy: the functions (`where`, `floor`, …) one
    formula needs to serve both a numpy generator and its exact torch version."""
    return torch if any(isinstance(v, torch.Tensor) for v in values) else np


def as_float(mask, like):
    """A boolean array as 0/1 in the float dtype of `like` (numpy arrays and torch tensors alike)."""
    return mask.to(like.dtype) if isinstance(mask, torch.Tensor) else mask.astype(like.dtype)
