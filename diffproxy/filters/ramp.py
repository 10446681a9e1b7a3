"""Ordered anchors along [0, 1], shared by the gradient map and the curve.

Anchor positions are parameterised as non-negative increments whose cumulative sum is divided by
its last value when that exceeds 1 (as DiffMat stores them), so any increments an optimiser reaches
give ordered positions inside [0, 1].
"""

from __future__ import annotations

import torch
from torch import Tensor

from .registry import float_param

MIN_GAP = 1e-6


def ordered_positions(increments: Tensor) -> Tensor:
    """[..., N] non-negative increments → [..., N] ordered positions in [0, 1]."""
    p = torch.cumsum(increments.clamp_min(0.0), dim=-1)
    return p / p[..., -1:].clamp_min(1.0)


def locate(x: Tensor, positions: Tensor) -> tuple[Tensor, Tensor]:
    """For values `x` [B, M] and positions [B|1, N], the segment index k ∈ [0, N−2] of each value and
    its fraction t ∈ [0, 1] between anchors k and k+1 (t is 0 before the first anchor and 1 after the
    last, so end values are held). Differentiable in `x` and `positions`."""
    pos = positions.expand(x.shape[0], -1).contiguous()
    k = (torch.searchsorted(pos, x.contiguous(), right=True) - 1).clamp(0, pos.shape[-1] - 2)
    left, right = pos.gather(1, k), pos.gather(1, k + 1)
    t = ((x - left) / (right - left).clamp_min(MIN_GAP)).clamp(0.0, 1.0)
    return k, t


def stack_params(p: dict, prefix: str, n: int) -> Tensor:
    """Scalar parameters prefix_0 … prefix_{n−1} as one [B|1, n] tensor."""
    return torch.stack(torch.broadcast_tensors(*[p[f"{prefix}_{i}"] for i in range(n)]), dim=-1).reshape(-1, n)


def step_specs(n: int) -> tuple:
    """Increment parameters step_0 … step_{n−1}; the default spaces the anchors evenly over [0, 1]."""
    return tuple(float_param(f"step_{i}", 0.0, 1.0, 0.0 if i == 0 else 1.0 / (n - 1),
                             doc=f"gap before anchor {i} (positions are cumulative sums)") for i in range(n))
