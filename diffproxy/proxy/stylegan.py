"""StyleGAN2 synthesis without noise: a learned 4×4 constant doubled up to R by modulated convs."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .config import NetworkConfig
from .layers import ModulatedConv2d, upsample_2x


def channels_at(res: int, cbase: int, cmax: int) -> int:
    """Feature channels at one resolution: min(cbase / res, cmax)."""
    return min(cbase // res, cmax)


class SynthesisBlock(nn.Module):
    """One resolution: (2× up-sampling conv0, unless first) → conv1 → skip toRGB added to the image."""

    def __init__(self, in_channels: int, out_channels: int, w_dim: int, first: bool, padding: str) -> None:
        super().__init__()
        self.conv0 = None if first else ModulatedConv2d(in_channels, out_channels, w_dim, up=True, padding=padding)
        self.conv1 = ModulatedConv2d(out_channels, out_channels, w_dim, padding=padding)
        self.torgb = ModulatedConv2d(out_channels, 1, w_dim, kernel_size=1, demodulate=False, activation=False,
                                     padding=padding)
        self.padding = padding

    def forward(self, x: Tensor, img: Tensor | None, w: Tensor) -> tuple[Tensor, Tensor]:
        if self.conv0 is not None:
            x = self.conv0(x, w)
        x = self.conv1(x, w)
        y = self.torgb(x, w)
        return x, y if img is None else upsample_2x(img, self.padding) + y


class StyleGANSynthesis(nn.Module):
    """Synthesis network of the paper's proxy (StyleGAN2, noise inputs off, one output channel).

    Returns the image in the network's nominal range [−1, 1] (not clamped).
    """

    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        resolutions = [2 ** k for k in range(2, cfg.res.bit_length())]
        chans = [channels_at(r, cfg.cbase, cfg.cmax) for r in resolutions]
        self.const = nn.Parameter(torch.randn(chans[0], 4, 4))
        self.blocks = nn.ModuleList(
            SynthesisBlock(chans[max(i - 1, 0)], c, cfg.w_dim, first=i == 0, padding=cfg.padding)
            for i, c in enumerate(chans))

    def forward(self, w: Tensor, theta: Tensor | None = None) -> Tensor:
        """`theta` is unused: the paper's synthesis sees θ only through w."""
        x = self.const.unsqueeze(0).expand(w.shape[0], -1, -1, -1)
        img = None
        for block in self.blocks:
            x, img = block(x, img, w)
        return img
