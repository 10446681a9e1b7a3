"""From the continuous PPTBF field to a mask: the coverage cut, pixel coverage, display remap.

The threshold parameter is the foreground fraction (§6.4 of the notes). Rendered with
`antialias`, each pixel holds the fraction of its footprint above the cut, from a first-order
(gradient) model of the field: pixels away from the contour stay exactly 0 or 1, contour pixels
get their coverage, and `mask > 0.5` is the binary mask `field > cut`. That coverage is what makes
a 512² mask box-filtered to 128² match the 128² mask.

The cut is the one at which the anti-aliased mask covers exactly `threshold` of the image (the
quantile of the field under that coverage model; the binary mask's fraction differs from it by
under half the contour's share of the pixels). It is found by bisection, and its gradient is the
implicit one: it moves with the contour pixels, each weighted by 1/(its field's range), so that
the coverage stays at `threshold`. The field's plain (1 − threshold) quantile, one pixel's value,
would not do: which pixel it is changes whenever two pixels near the cut swap rank (at 48² every
10⁻³ or so of `window_blend`), and its derivative jumps between single pixels' slopes each time,
so the mask's gradient would say nothing about where the contour goes.
"""

from __future__ import annotations

import torch

from .scalars import Scalar, plain

BISECTION_STEPS = 34  # from the field's whole range (plus 2) to below float32 resolution
FLAT = 1e-12  # pixel ranges under this are a plateau: the pixel is 0 or 1, as in the binary mask


def pixel_range(field: torch.Tensor) -> torch.Tensor:
    """The range of a periodic field (H, W) over each square pixel under its linear model."""
    gx = 0.5 * (torch.roll(field, -1, 1) - torch.roll(field, 1, 1))
    gy = 0.5 * (torch.roll(field, -1, 0) - torch.roll(field, 1, 0))
    return gx.abs() + gy.abs()


def coverage(field: torch.Tensor, width: torch.Tensor, cut: torch.Tensor) -> torch.Tensor:
    """Per-pixel coverage above `cut` of a field with pixel ranges `width` (`pixel_range`)."""
    flat = width <= FLAT
    cover = (0.5 + (field - cut) / torch.where(flat, torch.ones_like(width), width)).clamp(0.0, 1.0)
    return torch.where(flat, (field > cut).to(field.dtype), cover)


def coverage_cut(field: torch.Tensor, threshold: Scalar) -> torch.Tensor:
    """The cut (0-dim) at which the anti-aliased mask of `field` (H, W) covers a fraction `threshold`.

    Differentiable in the field and in `threshold` (implicitly: d cut = d(coverage) / Σ 1/range
    over the contour pixels).
    """
    width = pixel_range(field)
    pixels = field.numel()
    with torch.no_grad():
        f, w = field.detach(), width.detach()
        # everything covered, nothing covered (a margin, so a plateau pixel at either end is too)
        lo, hi = (f - w / 2).min() - 1.0, (f + w / 2).max() + 1.0
        target = plain(threshold) * pixels
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if coverage(f, w, mid).sum() > target:
                lo = mid
            else:
                hi = mid
        cut = 0.5 * (lo + hi)
        contour = (w > FLAT) & ((f - cut).abs() < w / 2)
        slope = -(contour / w.clamp(min=FLAT)).sum()  # d coverage / d cut
    needs_grad = field.requires_grad or (isinstance(threshold, torch.Tensor) and threshold.requires_grad)
    if not needs_grad or slope == 0:
        return cut
    excess = coverage(field, width, cut).sum() - threshold * pixels  # 0 in value, up to the bisection
    return cut - (excess - excess.detach()) / slope


def coverage_mask(field: torch.Tensor, cut: torch.Tensor, antialias: bool = True) -> torch.Tensor:
    """The foreground mask of a periodic field (H, W): binary, or per-pixel coverage if `antialias`."""
    if not antialias:
        return (field > cut).to(field.dtype)
    return coverage(field, pixel_range(field), cut)


def display_remap(field: torch.Tensor) -> torch.Tensor:
    """semiproctex's approximate equalisation to [0, 1]: min → 0, mean → ½, max → 1, linear between."""
    lo, mean, hi = field.min(), field.mean(), field.max()
    below = 0.5 * (field - lo) / (mean - lo).clamp(min=1e-12)
    above = 0.5 + 0.5 * (field - mean) / (hi - mean).clamp(min=1e-12)
    return torch.where(field <= mean, below, above).clamp(0.0, 1.0)
