"""Tiny stand-ins for the proxy tests: a fast tileable generator and a cheap perceptual loss.

They keep the proxy tests independent of the real generators and of the VGG19 backbone (whose
construction alone takes seconds on a CPU).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from diffproxy.generators.base import Generator, pixel_centres
from diffproxy.params import ParamSpace, ParamSpec
from diffproxy.proxy import NetworkConfig, Preset, TrainConfig


class StandInStripes(Generator):
    """Smooth stripes: an integer count, a continuous contrast, a fixed parameter, a bool orientation."""

    name = "_proxytest_stripes"
    stochastic = False
    space = ParamSpace((
        ParamSpec("count", "int", 1, 8, 2, artist_low=1, artist_high=4),
        ParamSpec("contrast", "float", 0.0, 1.0, 0.5, artist_low=0.2, artist_high=0.9),
        ParamSpec("fixed", "float", 0.0, 1.0, 0.0, artist_low=0.0, artist_high=0.0),
        ParamSpec("horizontal", "bool", 0, 1, False, mean=0.5),
    ))

    def _render(self, p, res, seed):
        x, y = pixel_centres(res)
        return 0.5 + 0.5 * p["contrast"] * np.sin(2 * np.pi * p["count"] * (y if p["horizontal"] else x))


STRIPES = StandInStripes()   # registered only inside the `standin_generators` fixture (conftest.py)


class AnalyticStripesProxy(nn.Module):
    """An exact differentiable twin of `StandInStripes` (what a perfect proxy would be)."""

    def __init__(self, res: int = 16) -> None:
        super().__init__()
        self.space, self.generator, self.seed, self.res = STRIPES.space, STRIPES.name, 0, res
        self.card = {"backbone": None}
        self.anchor = nn.Parameter(torch.zeros(()), requires_grad=False)  # gives the module a device

    def forward(self, theta: Tensor) -> Tensor:
        raw = torch.from_numpy(self.space.denormalize_array(np.zeros(len(self.space)))).float()
        spans = torch.tensor([s.span for s in self.space], dtype=torch.float32)
        values = raw + theta * spans
        count, contrast, horizontal = (values[:, i, None, None, None] for i in (0, 1, 3))
        t = (torch.arange(self.res, dtype=torch.float32) + 0.5) / self.res
        along_x = torch.sin(2 * torch.pi * count * t.view(1, 1, 1, -1)).expand(-1, -1, self.res, -1)
        along_y = torch.sin(2 * torch.pi * count * t.view(1, 1, -1, 1)).expand(-1, -1, -1, self.res)
        return 0.5 + 0.5 * contrast * ((1 - horizontal) * along_x + horizontal * along_y)


class StandInPerceptual(nn.Module):
    """Same call signature as `diffproxy.perceptual.PerceptualLoss`, from a fixed random filter bank."""

    backbone_name = "standin-filters"

    def __init__(self) -> None:
        super().__init__()
        g = torch.Generator().manual_seed(0)
        self.register_buffer("filters", torch.randn(8, 1, 3, 3, generator=g))

    def forward(self, x: Tensor, target: Tensor, reduction: str = "mean") -> dict[str, Tensor]:
        fx, ft = F.relu(F.conv2d(x, self.filters)), F.relu(F.conv2d(target, self.filters)).detach()
        gx = torch.einsum("bchw,bdhw->bcd", fx, fx) / fx[0, 0].numel()
        gt = torch.einsum("bchw,bdhw->bcd", ft, ft) / ft[0, 0].numel()
        out = {"feature": (fx - ft).abs().mean(dim=(1, 2, 3)), "style": (gx - gt).abs().mean(dim=(1, 2))}
        return {k: v.mean() for k, v in out.items()} if reduction == "mean" else out


def tiny_preset(arch: str = "stylegan2", res: int = 16, **train) -> Preset:
    """A network of a few thousand weights; `train` overrides the recipe."""
    if arch == "stylegan2":
        net = NetworkConfig("stylegan2", res, 16, cbase=16 * res, cmax=16)
    else:
        net = NetworkConfig("fourier", res, 16, frequencies=4, width=16, depth=2, refine=1)
    return Preset(f"tiny-{arch}", net, TrainConfig(**{"batch": 4, "eval_n": 8, **train}), "test preset")
