"""PPTBF, point process texture basis functions (Guehl et al. 2020), thresholded to a structure mask.

PPTBF(x) = Σ_k W_k(x)·F_k(x) over the feature points nearest to x: a window W blending the
cellular window of the cell holding x with radial windows of the nearby points, times a feature F,
a per-cell mixture of stringed Gabor kernels. The field is cut where its anti-aliased mask covers
a fraction `threshold` (its quantile under the pixel coverage model), so `threshold` is the
foreground fraction of the mask (§6 of the generator notes; `threshold`).

Evaluation is in torch, per pixel, on CPU or CUDA (`pattern`): the 18 point-process tilings
(`tilings`) build a small table of cells per image (`cells`), each pixel gathers the
cells of its 3×3 neighbouring blocks, keeps the 18 nearest under the cell distance, and evaluates
the windows (`window`) and kernels (`feature`) on them. Parameters: `space`.

Resolution independence and tiling: `zoom` counts cells across the image, and the lattice that zoom,
aspect and rotation describe is snapped to whole periods of the tiling (`lattice`). Every
tiling therefore tiles on the torus at every parameter value; rotation moves in lattice steps
(about 1/zoom radians). Turbulence frequencies are whole noise cells per image for the same reason.

The rendered image is the mask with analytic anti-aliasing: pixels off the contour are exactly
0 or 1 and `image > 0.5` is the binary mask `field > cut` (see `threshold`).

`render_torch` runs the same evaluation with the continuous parameters as 0-d tensors (`scalars`),
so it is the same image and differentiable in them; batch items are evaluated one after the other,
each with its own cell table.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from ...params import Params
from .. import register
from ..base import Generator, check_resolution
from .pattern import PPTBFPattern, one_cpu_thread, snapped_lattice
from .space import SEMIPROCTEX_EXAMPLES, SPACE, STEPWISE, Settings, from_semiproctex
from .threshold import coverage_cut, coverage_mask, display_remap

__all__ = ["SEMIPROCTEX_EXAMPLES", "SPACE", "STEPWISE", "PPTBFGenerator", "PPTBFPattern", "Settings",
           "from_semiproctex", "image_lattice", "pptbf_field", "pptbf_mask", "pptbf_masks", "raw_field"]


def image_lattice(params: Mapping[str, Any] | None) -> np.ndarray:
    """The snapped image lattice M (2×2): lattice units (tiling blocks) per image along each image axis."""
    return snapped_lattice(Settings.of(params))


def raw_field(params: Mapping[str, Any] | None, res: int, seed: int = 0, device: str | torch.device = "cpu"
              ) -> torch.Tensor:
    """The PPTBF field (res, res) before any normalisation; `threshold.coverage_cut` of it is the cut."""
    return PPTBFPattern(Settings.of(params), seed, device).grid(check_resolution(res))


def pptbf_field(params: Mapping[str, Any] | None, res: int, seed: int = 0, device: str | torch.device = "cpu"
                ) -> torch.Tensor:
    """The continuous PPTBF (res, res) in [0, 1], remapped for display (min 0, mean ½, max 1).

    A soft target: the remap is monotonic, so its (1 − threshold) quantile gives the binary mask
    up to contour pixels.
    """
    return display_remap(raw_field(params, res, seed, device))


def settings_mask(settings: Settings, res: int, seed: int, device: torch.device, antialias: bool = True
                  ) -> torch.Tensor:
    """The structure mask (res, res) of typed settings (floats, or 0-d tensors for gradients)."""
    with one_cpu_thread(device):
        field = PPTBFPattern(settings, seed, device).grid(res)
        return coverage_mask(field, coverage_cut(field, settings.threshold), antialias)


def pptbf_mask(params: Mapping[str, Any] | None, res: int, seed: int = 0, device: str | torch.device = "cpu",
               antialias: bool = True) -> torch.Tensor:
    """The structure mask (res, res): binary, or with anti-aliased contour pixels (`mask > 0.5` is binary)."""
    return settings_mask(Settings.of(params), check_resolution(res), seed, torch.device(device), antialias)


def pptbf_masks(params: Sequence[Mapping[str, Any]], res: int, seed: int = 0, device: str | torch.device = "cpu",
                antialias: bool = True) -> torch.Tensor:
    """Masks of many parameter sets (B, res, res) on `device`, each exactly as `pptbf_mask` makes it.

    Images are evaluated one after the other (each has its own cell table and chunking), which keeps
    a batch bit-identical to single renders; on a GPU one 256² image already fills the device.
    """
    res = check_resolution(res)
    if not len(params):
        return torch.zeros(0, res, res, device=device)
    with one_cpu_thread(torch.device(device)):
        return torch.stack([pptbf_mask(p, res, seed, device, antialias) for p in params])


class PPTBFGenerator(Generator):
    """PPTBF structure masks (anti-aliased); `device` picks where torch evaluates (CPU by default)."""

    name = "pptbf"
    space = SPACE
    stochastic = False
    mask = True
    description = "PPTBF (Guehl et al. 2020) structure mask: 18 tilings, cellular/radial windows, Gabor features"

    def __init__(self, device: str | torch.device = "cpu"):
        self.device = torch.device(device)

    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        return pptbf_mask(params, res, seed, self.device).cpu().numpy()

    def render_batch(self, params: Sequence[Mapping[str, Any]], res: int = 256, seed: int = 0) -> np.ndarray:
        masks = pptbf_masks([self.space.validate(p) for p in params], check_resolution(res), seed, self.device)
        return masks.clamp(0.0, 1.0).cpu().numpy().astype(np.float32)

    def _render_torch(self, discrete: dict[str, int], continuous: dict[str, torch.Tensor], res: int,
                      seed: int) -> torch.Tensor:
        items = next(iter(continuous.values()))
        images = []
        for i in range(len(items)):
            values = {name: column[i] for name, column in continuous.items()}
            numbers = self.space.clamp({**discrete, **{name: float(v.detach()) for name, v in values.items()}})
            images.append(settings_mask(replace(Settings(**numbers), **values), res, seed, items.device))
        return torch.stack(images)


register(PPTBFGenerator())
