"""PPTBF feature functions: per-cell mixtures of stringed Gabor kernels, and the five mixture modes.

Each cell holds J kernels (J between Jmin and Jmax, drawn per cell). A kernel is a Gaussian-like
envelope e^{−r·σᵢ/F} times a raised-cosine stripe profile (½ + ½·cos(π·φ·√(κ²δx² + δy²)))^{1/τ},
where δ is the offset from the kernel centre in units of the cell's half-size, rotated by a random
angle and squashed along y by 2^aniso. Kernel parameters are drawn once per cell in the table and
gathered per pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .pptbf_cells import CellTable
from .pptbf_window import blend_norm

SALT_KERNEL_COUNT = 401
SALT_KERNEL = 402
KERNEL_DRAWS = 6
CENTRE_REACH = 0.99
MIXTURES = ("window_only", "random_sign_sum", "positive_sum", "bombing", "max")


@dataclass
class Kernels:
    """Kernel parameters per cell: count (N,) and (N, J, …) tensors."""

    count: torch.Tensor
    centre: torch.Tensor
    cos: torch.Tensor
    sin: torch.Tensor
    sigma: torch.Tensor
    prior: torch.Tensor
    amplitude: torch.Tensor


@dataclass(frozen=True)
class FeatureShape:
    """The per-image scalars that shape every kernel."""

    aniso: float
    norm: float
    frequency: int
    thickness: float
    curvature: float
    footprint: float


def build_kernels(cells: CellTable, jmin: int, jmax: int, pull: float, orientation: float,
                  sigcos: float, sigcos_var: float) -> Kernels:
    """Draw every cell's kernels: centres in the cell pulled towards the point by `pull` (γ)."""
    lo, hi = min(jmin, jmax), max(jmin, jmax)
    size = max(hi, 1)
    n = len(cells.point)
    count = lo + torch.floor((hi - lo) * cells.draw(SALT_KERNEL_COUNT, 1)[:, 0]).to(torch.int64)
    u = cells.draw(SALT_KERNEL, KERNEL_DRAWS * size).view(n, size, KERNEL_DRAWS)
    centre = cells.centre[:, None] + CENTRE_REACH * cells.half[:, None] * (2 * u[..., 0:2] - 1)
    centre = pull * cells.point[:, None] + (1 - pull) * centre
    theta = orientation * math.pi * (2 * u[..., 2] - 1)
    v = 2 * u[..., 5] - 1
    return Kernels(count, centre, torch.cos(theta), torch.sin(theta), sigcos * (1 + u[..., 3] * sigcos_var),
                   u[..., 4], torch.sign(v) * (0.25 + 0.75 * v.abs()))


def kernel_terms(x: torch.Tensor, rows: torch.Tensor, half: torch.Tensor, kernels: Kernels,
                 shape: FeatureShape) -> tuple[torch.Tensor, ...]:
    """Stripe profile ff, envelope, radius r and activity of every kernel, each (P, K, J).

    x: (P, 2) lattice points; rows: (P, K) table rows of the kept cells; half: (P, K, 2) their
    half-sizes.
    """
    delta = (x[:, None, None, :] - kernels.centre[rows]) / half[:, :, None, :]
    c, s = kernels.cos[rows], kernels.sin[rows]
    dx = c * delta[..., 0] - s * delta[..., 1]
    dy = (s * delta[..., 0] + c * delta[..., 1]) * 2.0 ** -shape.aniso
    r = blend_norm(torch.stack([dx, dy], -1), shape.norm)
    if shape.frequency:
        band = torch.sqrt(shape.curvature ** 2 * dx * dx + dy * dy)
        ff = (0.5 + 0.5 * torch.cos(math.pi * shape.frequency * band)) ** (1.0 / (shape.thickness + 1e-4))
    else:
        ff = torch.ones_like(r)
    sigma = kernels.sigma[rows]
    envelope = torch.exp(-r * sigma / shape.footprint)
    active = torch.arange(r.shape[-1], device=r.device) < kernels.count[rows][..., None]
    return ff, envelope, r, sigma, active


def apply_phase(f: torch.Tensor, phase: float) -> torch.Tensor:
    """F·cos²ψ + (1 − F)·sin²ψ with ψ = phase·π/2: phase 1 inverts the feature."""
    if phase == 0.0:
        return f
    c2 = math.cos(phase * math.pi / 2) ** 2
    return f * c2 + (1 - f) * (1 - c2)


def cell_features(mode: int, ff: torch.Tensor, envelope: torch.Tensor, active: torch.Tensor,
                  amplitude: torch.Tensor, jmax: int, phase: float) -> torch.Tensor:
    """F_k per kept cell (P, K) for the windowed modes 1 (random-sign sum) and 2 (positive sum)."""
    term = torch.where(active, ff * envelope, torch.zeros_like(ff))
    if mode == 1:
        f = 0.5 + 0.5 * (term * amplitude).sum(-1)
    else:
        f = term.sum(-1) / max(jmax // 2, 1)
    return apply_phase(f, phase)


def unwindowed_feature(mode: int, ff: torch.Tensor, envelope: torch.Tensor, r: torch.Tensor, sigma: torch.Tensor,
                       active: torch.Tensor, prior: torch.Tensor, footprint: float, phase: float) -> torch.Tensor:
    """The pixel value (P,) of modes 3 (bombing) and 4 (max), which ignore the window.

    Bombing: among kernels with r < F/σ and ff > ½, the one with the highest prior sets the value
    2·(ff − ½)·envelope (0 where none qualifies). Max: the largest ff·envelope.
    """
    if mode == 3:
        eligible = active & (r * sigma < footprint) & (ff > 0.5)
        score = torch.where(eligible, prior, torch.full_like(prior, -1.0)).flatten(1)
        best = score.argmax(1, keepdim=True)
        value = (2 * (ff - 0.5) * envelope).flatten(1).gather(1, best)[:, 0]
        f = torch.where(score.gather(1, best)[:, 0] >= 0, value, torch.zeros_like(value))
    else:
        f = torch.where(active, ff * envelope, torch.zeros_like(ff)).flatten(1).amax(1)
    return apply_phase(f, phase)
