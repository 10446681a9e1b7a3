"""Fourier-coordinate synthesis: tileable sin/cos features of (x, y), gated and FiLM-modulated by w.

Why it exists: on a few CPU cores the StyleGAN2 synthesis learns the generators' periodic layouts
slowly, because it must build every frequency from a 4×4 constant by up-sampling. Here the
integer frequencies 1…K of x and y are given (integer frequencies keep the output on the torus),
w gates them (which frequencies and phases θ calls for) and a per-pixel MLP with FiLM modulation
combines them; optional 3×3 circular convs at the end sharpen edges.

With `count_harmonics` = M > 0 the network also gets *count features*: for every integer parameter
n of the space (a count of bricks, tiles, stripes…), sin/cos(2π·h·n(θ)·x) and (…·y) for the
harmonics h ∈ {½, 1, …, M}. At the integer counts the generator renders they are integer (or, for
h = ½, half-integer: alternate rows) frequencies, so the layout the count implies is given rather
than learnt; between integers they vary smoothly, which is what an optimiser's gradient needs.
With `count_pairs` the layout of two counts together is given too: sin/cos(2π·(h·n_i·y ± h'·n_j·x))
for every ordered pair of integer parameters, with h' = h ("equal") or every pair of harmonics
("mixed"). Skewed patterns need it (stripes: phase N·y − shift·x), and so do staggered ones (brick
rows alternate their joints: half-frequency y waves times whole-frequency x waves), since a per-pixel
MLP only approximates the product of separate x and y waves.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import Tensor, nn
import torch.nn.functional as F

from .config import NetworkConfig
from .layers import EqualizedLinear, ModulatedConv2d, lrelu

FILM_INIT_SCALE = 0.1


def fourier_features(res: int, frequencies: int) -> Tensor:
    """[4K, res, res]: sin and cos of 2πk·x and 2πk·y at pixel centres, k = 1…K."""
    t = (torch.arange(res, dtype=torch.float64) + 0.5) / res
    y, x = torch.meshgrid(t, t, indexing="ij")
    k = torch.arange(1, frequencies + 1, dtype=torch.float64)[:, None, None]
    feats = [torch.sin(2 * math.pi * k * x), torch.cos(2 * math.pi * k * x),
             torch.sin(2 * math.pi * k * y), torch.cos(2 * math.pi * k * y)]
    return torch.cat(feats).float()


class FiLMConv1x1(nn.Module):
    """Per-pixel linear layer whose output is scaled by (1 + γ(w)) and shifted by β(w), then lrelu.

    γ and β start small (`FILM_INIT_SCALE`): at full scale the modulations compound over the
    layers and the untrained network's output spreads over ±25 instead of about ±1.
    """

    def __init__(self, in_channels: int, out_channels: int, w_dim: int) -> None:
        super().__init__()
        self.linear = EqualizedLinear(in_channels, out_channels)
        self.gamma = EqualizedLinear(w_dim, out_channels, init_scale=FILM_INIT_SCALE)
        self.beta = EqualizedLinear(w_dim, out_channels, init_scale=FILM_INIT_SCALE)

    def forward(self, x: Tensor, w: Tensor) -> Tensor:
        weight = self.linear.weight * self.linear.weight_gain
        y = F.conv2d(x, weight[:, :, None, None], self.linear.bias * self.linear.bias_gain)
        return lrelu(y * (1 + self.gamma(w))[:, :, None, None] + self.beta(w)[:, :, None, None])


class CountFeatures(nn.Module):
    """θ → [B, C, R, R]: sin and cos of 2π·h·n(θ)·x and of 2π·h·n(θ)·y, n the raw counts.

    `pairs` "equal" adds sin and cos of 2π·h·(n_i·y + σ·n_j·x) for ordered pairs i ≠ j and σ = ±1
    (the swapped pair gives the remaining combinations up to sign); "mixed" adds 2π·(h·n_i·y + σ·h'·n_j·x)
    for every pair of harmonics (h, h').
    """

    def __init__(self, res: int, counts: Sequence[tuple[int, float, float]], harmonics: int,
                 pairs: str = "none") -> None:
        super().__init__()
        self.register_buffer("index", torch.tensor([i for i, _, _ in counts], dtype=torch.long), persistent=False)
        self.register_buffer("low", torch.tensor([lo for _, lo, _ in counts], dtype=torch.float32), persistent=False)
        self.register_buffer("span", torch.tensor([sp for _, _, sp in counts], dtype=torch.float32), persistent=False)
        self.register_buffer("harmonics", torch.tensor([0.5] + list(range(1, harmonics + 1)), dtype=torch.float32),
                             persistent=False)
        self.register_buffer("t", (torch.arange(res, dtype=torch.float32) + 0.5) / res, persistent=False)
        levels = [0.5] + list(range(1, harmonics + 1))
        combos = [(i, j, s, hi, hj) for i in range(len(counts)) for j in range(len(counts)) if i != j
                  for s in (1.0, -1.0) for hi in levels for hj in levels
                  if pairs == "mixed" or (pairs == "equal" and hi == hj)]
        self.register_buffer("pair_i", torch.tensor([c[0] for c in combos], dtype=torch.long), persistent=False)
        self.register_buffer("pair_j", torch.tensor([c[1] for c in combos], dtype=torch.long), persistent=False)
        self.register_buffer("pair_y", torch.tensor([c[3] for c in combos], dtype=torch.float32), persistent=False)
        self.register_buffer("pair_x", torch.tensor([c[2] * c[4] for c in combos], dtype=torch.float32),
                             persistent=False)
        self.channels = 4 * len(counts) * len(self.harmonics) + 2 * len(combos)

    def forward(self, theta: Tensor) -> Tensor:
        n = self.low + self.span * theta[:, self.index]                              # [B, N]
        phase = 2 * math.pi * (n[:, :, None] * self.harmonics)[..., None] * self.t  # [B, N, H, R]
        waves = torch.cat([torch.sin(phase), torch.cos(phase)], dim=1).flatten(1, 2)  # [B, 2NH, R]
        r = self.t.shape[0]
        along_x = waves[:, :, None, :].expand(-1, -1, r, -1)
        along_y = waves[:, :, :, None].expand(-1, -1, -1, r)
        if not len(self.pair_i):
            return torch.cat([along_x, along_y], dim=1)
        a = (n[:, self.pair_i] * self.pair_y)[..., None, None]                            # [B, Q, 1, 1]
        b = (n[:, self.pair_j] * self.pair_x)[..., None, None]
        plane = 2 * math.pi * (a * self.t[:, None] + b * self.t[None, :])                # [B, Q, R, R]
        skewed = torch.cat([torch.sin(plane), torch.cos(plane)], dim=1)
        return torch.cat([along_x, along_y, skewed], dim=1)


class FourierSynthesis(nn.Module):
    """(w, θ) → image in the nominal range [−1, 1], built at full resolution from Fourier features.

    `counts` lists (input index, raw low, raw span) of the integer parameters, for count features.
    """

    def __init__(self, cfg: NetworkConfig, counts: Sequence[tuple[int, float, float]] = ()) -> None:
        super().__init__()
        self.register_buffer("features", fourier_features(cfg.res, cfg.frequencies), persistent=False)
        self.counts = (CountFeatures(cfg.res, counts, cfg.count_harmonics, cfg.count_pairs)
                       if cfg.count_harmonics and counts else None)
        n_feat = self.features.shape[0]
        n_in = n_feat + (self.counts.channels if self.counts is not None else 0)
        self.gate = EqualizedLinear(cfg.w_dim, n_feat, bias_init=1.0)
        n_mlp = cfg.depth - cfg.refine
        self.mlp = nn.ModuleList(FiLMConv1x1(n_in if i == 0 else cfg.width, cfg.width, cfg.w_dim)
                                 for i in range(n_mlp))
        self.refine = nn.ModuleList(ModulatedConv2d(cfg.width, cfg.width, cfg.w_dim, padding=cfg.padding)
                                    for _ in range(cfg.refine))
        self.to_image = ModulatedConv2d(cfg.width, 1, cfg.w_dim, kernel_size=1, demodulate=False,
                                        activation=False, padding=cfg.padding)

    def forward(self, w: Tensor, theta: Tensor) -> Tensor:
        x = self.features.unsqueeze(0) * self.gate(w)[:, :, None, None]
        if self.counts is not None:
            x = torch.cat([x, self.counts(theta)], dim=1)
        for layer in self.mlp:
            x = layer(x, w)
        for conv in self.refine:
            x = conv(x, w)
        return self.to_image(x, w)
