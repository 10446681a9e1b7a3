"""Stripes (Substance): N parallel stripes per image, skewed by an integer shift, with soft edges.

The phase is t = frac(y·N − x·shift). A stripe of width w' = width·(1 − softness/2) is centred
at t = ½. Its edges are box-blurred by the softness kernel (softness·width/2 wide) and then by the
pixel footprint, both in closed form. Counts are integers, so the pattern closes on the torus.
Substance's Align and Filtering are held fixed: centred stripes, always (analytically) filtered.
"""

from __future__ import annotations

import numpy as np
import torch

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator
from .torch_params import ParamGroup, cached_by_counts, merge
from .shapes import lower_bound, ramp_integral

SPACE = ParamSpace((
    ParamSpec("stripes", "int", 1, 100, 10, mean=12, std=8, artist_low=2, artist_high=40,
              doc="number of stripes N across the image height"),
    ParamSpec("width", "float", 0.0, 1.0, 0.5, mean=0.5, std=0.2, artist_low=0.1, artist_high=0.9,
              doc="stripe width as a fraction of the period"),
    ParamSpec("softness", "float", 0.0, 1.0, 0.0, mean=0.2, std=0.35, artist_low=0.0, artist_high=1.0,
              doc="edge blur; 1 turns each stripe into a triangle as wide as the stripe"),
    ParamSpec("shift", "int", 0, 20, 10, mean=0, std=6, artist_low=0, artist_high=20,
              doc="skew: the phase advances by this many periods across the image width"),
))


def smoothed_step(z, blur, footprint):
    """A unit step at z = 0, box-blurred by width `blur` and then by width `footprint` (> 0).

    `z`, `blur` and `footprint` are numpy arrays or floats, or torch tensors (the exact torch
    version, one footprint per item)."""
    blur = lower_bound(blur, 1e-3 * footprint)
    lo = (z + 0.5 * (blur - footprint)) / blur
    return (ramp_integral(lo + footprint / blur) - ramp_integral(lo)) * (blur / footprint)


def stripe_profile(d, width, softness, footprint):
    """Pixel value at distance `d` ∈ [0, ½] (in periods) from a stripe centre.

    Softness trades plateau for ramps and keeps the foot at `width` (plateau + blur = width). A
    footprint near a period wide can reach the neighbouring stripes, so their edges are summed too.
    """
    blur = 0.5 * softness * width
    plateau = width - blur
    value = 0.0 * d
    for k in (-1.0, 0.0, 1.0):
        value = value + smoothed_step(d + k + 0.5 * plateau, blur, footprint)
        value = value - smoothed_step(d + k - 0.5 * plateau, blur, footprint)
    return value


def phase_index(res: int, n: int, shift: int) -> np.ndarray:
    """Each pixel's phase as an index into 2·res profile samples (doubled to skip a modulo).

    On the pixel grid the phase is a multiple of 1/(2·res), so the profile is evaluated once per
    distinct phase and gathered with exact integer phases.
    """
    period = 2 * res
    odd = 2 * np.arange(res, dtype=np.int64) + 1
    return (odd * n % period)[:, None] + (period - odd * shift % period)[None, :]


@cached_by_counts
def phase_table(res: int, n: int, shift: int, device: torch.device) -> torch.Tensor:
    """`phase_index` flattened, as a tensor on `device`: building it (a fresh (res, res) integer
    array) costs more than the gather it serves."""
    return torch.from_numpy(phase_index(res, n, shift).ravel()).to(device)


def footprint_in_periods(res: int, n: int, shift: int) -> float:
    """The pixel's footprint in periods: both axes' boxes folded into one of equal variance. A box
    one period wide already averages to the mean, so wider footprints are capped there."""
    return min(float(np.hypot(n, shift)) / res, 1.0)


class StripesGenerator(Generator):
    name = "stripes"
    space = SPACE
    description = "parallel stripes: count, width, soft edges and an integer skew"

    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        n, shift = params["stripes"], params["shift"]
        phases = np.arange(2 * res) / (2 * res)
        profile = stripe_profile(np.abs(phases - 0.5), params["width"], params["softness"],
                                 footprint_in_periods(res, n, shift))
        return np.tile(profile.astype(np.float32), 2)[phase_index(res, n, shift)]

    def _render_torch_groups(self, parts: list[ParamGroup], res: int, seed: int) -> torch.Tensor:
        """Every item's profile in one pass, whatever its counts (they only set its footprint and
        its phases), then one gather per group from its cached phase table."""
        width = torch.cat([part.continuous["width"] for part in parts])[:, None]
        softness = torch.cat([part.continuous["softness"] for part in parts])[:, None]
        device = width.device
        footprint = torch.tensor([footprint_in_periods(res, part.discrete["stripes"], part.discrete["shift"])
                                  for part in parts for _ in range(len(part.index))],
                                 dtype=torch.float32, device=device)[:, None]
        phases = torch.arange(2 * res, device=device, dtype=torch.float32) / (2 * res)
        profile = stripe_profile((phases - 0.5).abs(), width, softness, footprint).repeat(1, 2)  # (b, 4·res)

        images = []
        for part, rows in zip(parts, profile.split([len(part.index) for part in parts])):
            phases_of_pixels = phase_table(res, part.discrete["stripes"], part.discrete["shift"], device)
            images.append((part.index, rows.index_select(1, phases_of_pixels).view(-1, res, res)))
        return merge(images)


register(StripesGenerator())
