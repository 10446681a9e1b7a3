"""Stand-ins for the mask-fitting tests: a cheap binary-mask generator and its smooth analytic proxy.

Stripes whose duty cycle is `threshold` (so, like the PPTBF, `threshold` is the foreground
fraction), an integer count, a fixed parameter and a bool orientation: every kind the fitter has
to handle, rendered in microseconds instead of the PPTBF's tenths of a second.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from diffproxy.generators.base import Generator, pixel_centres
from diffproxy.params import ParamSpace, ParamSpec


class StandInMaskStripes(Generator):
    """Binary stripes: foreground where cos(2π·count·t) > cos(π·threshold), t along x or y."""

    name = "_masktest_stripes"
    stochastic = False
    mask = True
    space = ParamSpace((
        ParamSpec("threshold", "float", 0.0, 1.0, 0.5, artist_low=0.1, artist_high=0.9),
        ParamSpec("count", "int", 1, 8, 2, artist_low=1, artist_high=6),
        ParamSpec("fixed", "float", 0.0, 1.0, 0.0, artist_low=0.0, artist_high=0.0),
        ParamSpec("horizontal", "bool", 0, 1, False, mean=0.5),
    ))

    def _render(self, p, res, seed):
        x, y = pixel_centres(res)
        t = y if p["horizontal"] else x
        return (np.cos(2 * np.pi * p["count"] * t) > np.cos(np.pi * p["threshold"])).astype(np.float32)


MASK_STRIPES = StandInMaskStripes()   # registered only inside the `standin_generators` fixture (conftest.py)


class AnalyticMaskProxy(nn.Module):
    """A smooth differentiable twin of `StandInMaskStripes` (a logistic edge instead of a hard one)."""

    def __init__(self, res: int = 16, sharpness: float = 12.0) -> None:
        super().__init__()
        self.space, self.generator, self.seed, self.res = MASK_STRIPES.space, MASK_STRIPES.name, 0, res
        self.card = {"backbone": None}
        self.sharpness = sharpness
        self.anchor = nn.Parameter(torch.zeros(()), requires_grad=False)  # gives the module a device

    def forward(self, theta: Tensor) -> Tensor:
        lows = torch.tensor([s.artist_low for s in self.space], dtype=torch.float32)
        spans = torch.tensor([s.span for s in self.space], dtype=torch.float32)
        v = lows + theta.float() * spans
        threshold, count, horizontal = (v[:, i, None, None, None] for i in (0, 1, 3))
        t = (torch.arange(self.res, dtype=torch.float32) + 0.5) / self.res
        along_x, along_y = t.view(1, 1, 1, -1), t.view(1, 1, -1, 1)
        t2 = (1 - horizontal) * along_x + horizontal * along_y
        return torch.sigmoid(self.sharpness * (torch.cos(2 * torch.pi * count * t2) - torch.cos(torch.pi * threshold)))
