"""From the continuous PPTBF field to a mask: quantile threshold, pixel coverage, display remap.

The threshold parameter is the foreground fraction (§6.4 of the notes): the cut is the field's
(1 − threshold) quantile, so coverage follows the parameter exactly and smoothly. The mask is
`field > cut`. Rendered with `antialias`, each pixel holds instead the fraction of its footprint
above the cut, from a first-order (gradient) model of the field: pixels away from the contour
stay exactly 0 or 1, contour pixels get their coverage, and `mask > 0.5` is the binary mask.
That coverage is what makes a 512² mask box-filtered to 128² match the 128² mask.

The cut is an order statistic of a whole number of pixels, so as a function of `threshold` it
is a staircase with no derivative. Its gradient in `threshold` is the staircase's slope at the
scale of `THRESHOLD_STEP` (a central difference of the exact cut, i.e. of the field's quantile
function, over ± that fraction of the pixels); its gradient in the field is that of the pixel it
picks.
"""

from __future__ import annotations

import torch

from .scalars import Scalar, linear_in, plain

THRESHOLD_STEP = 1e-3


def _rank(threshold: float, n: int) -> int:
    """How many of n pixels lie at or below the cut for a foreground fraction `threshold`."""
    return int(round((1.0 - threshold) * n))


def quantile_cut(field: torch.Tensor, threshold: Scalar) -> torch.Tensor:
    """The value with a fraction `threshold` of the pixels strictly above it (0-dim tensor)."""
    flat = field.flatten()
    n = flat.numel()
    below = _rank(plain(threshold), n)
    if below <= 0:
        return flat.min() - 1.0
    cut = flat.kthvalue(below).values
    if not (isinstance(threshold, torch.Tensor) and threshold.requires_grad):
        return cut
    with torch.no_grad():
        t = plain(threshold)
        lo, hi = min(t + THRESHOLD_STEP, 1.0), max(t - THRESHOLD_STEP, 0.0)
        ranks = [min(max(_rank(v, n), 1), n) for v in (lo, hi)]
        slope = (flat.kthvalue(ranks[0]).values - flat.kthvalue(ranks[1]).values) / (lo - hi)
    return linear_in(threshold, cut, slope)


def coverage_mask(field: torch.Tensor, cut: torch.Tensor, antialias: bool = True) -> torch.Tensor:
    """The foreground mask of a periodic field (H, W): binary, or per-pixel coverage if `antialias`."""
    above = (field > cut).to(field.dtype)
    if not antialias:
        return above
    gx = 0.5 * (torch.roll(field, -1, 1) - torch.roll(field, 1, 1))
    gy = 0.5 * (torch.roll(field, -1, 0) - torch.roll(field, 1, 0))
    width = gx.abs() + gy.abs()  # the field's range over a square pixel under the linear model
    flat = width <= 1e-12
    cover = (0.5 + (field - cut) / torch.where(flat, torch.ones_like(width), width)).clamp(0.0, 1.0)
    return torch.where(flat, above, cover)


def display_remap(field: torch.Tensor) -> torch.Tensor:
    """semiproctex's approximate equalisation to [0, 1]: min → 0, mean → ½, max → 1, linear between."""
    lo, mean, hi = field.min(), field.mean(), field.max()
    below = 0.5 * (field - lo) / (mean - lo).clamp(min=1e-12)
    above = 0.5 + 0.5 * (field - mean) / (hi - mean).clamp(min=1e-12)
    return torch.where(field <= mean, below, above).clamp(0.0, 1.0)
