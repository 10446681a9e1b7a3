"""PPTBF feature functions: per-cell mixtures of stringed Gabor kernels, and the five mixture modes.

Each cell holds J kernels (J between Jmin and Jmax, drawn per cell). A kernel is a Gaussian-like
envelope e^{−r·σᵢ/F} times a raised-cosine stripe profile (½ + ½·cos(π·φ·√(κ²δx² + δy²)))^{1/τ},
where δ is the offset from the kernel centre in units of the cell's half-size, rotated by a random
angle and squashed along y by 2^aniso, and r = ‖δ‖ in the feature norm. Kernel parameters are drawn
once per cell into a table and gathered per pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .cells import CellTable, take
from .scalars import Scalar, cos, shortcut
from .window import blend_norm, log_power, power

SALT_KERNEL_COUNT = 401
SALT_KERNEL = 402
KERNEL_DRAWS = 6
CENTRE_REACH = 0.99
MIXTURES = ("window_only", "random_sign_sum", "positive_sum", "bombing", "max")
INACTIVE_OFFSET = 1.0e4  # kernels a cell does not have map every x this far: zero envelope


QUANTITIES = ("a00", "a01", "b0", "a10", "a11", "b1", "sigma", "amplitude", "prior")


@dataclass
class Kernels:
    """Every cell's kernels: one (N, J) table per quantity (`QUANTITIES`), J = max(Jmin, Jmax),
    stacked in one (Q, N, J) tensor.

    Kernel i of a cell maps a lattice point x to δ = S·R(θᵢ)·(x − μᵢ)/d, with d the cell's
    half-size and S = diag(1, 2^−aniso), stored as the affine map δ = A·x + b so that a pixel
    needs one gather per quantity and no trigonometry. A cell has its first `count` kernels;
    the others have b so large (and σ > 0) that their envelope is 0.
    """

    table: torch.Tensor  # (len(QUANTITIES), N, J)
    count: torch.Tensor  # (N,) int64

    def gather(self, name: str, rows: torch.Tensor) -> torch.Tensor:
        """One quantity for the kept cells: rows (P, K) → (P, K, J), contiguous."""
        return take(self.table[QUANTITIES.index(name)], rows)

    def active(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every kernel that the cells at table rows (M,) have, as a flat list: the position (E,)
        in `rows` it belongs to, and its quantities (len(QUANTITIES), E) (one gather for all)."""
        per_row = self.count.index_select(0, rows)
        owner = torch.repeat_interleave(torch.arange(len(rows), device=rows.device), per_row)
        first = torch.cumsum(per_row, 0) - per_row
        index = torch.arange(len(owner), device=rows.device) - first.index_select(0, owner)
        flat = rows.index_select(0, owner) * self.table.shape[2] + index
        return owner, self.table.flatten(1).index_select(1, flat)


@dataclass(frozen=True)
class FeatureShape:
    """The per-image scalars that shape every kernel."""

    norm: Scalar
    frequency: int
    thickness: Scalar
    curvature: Scalar
    footprint: float


def build_kernels(cells: CellTable, jmin: int, jmax: int, pull: Scalar, orientation: Scalar,
                  sigcos: Scalar, sigcos_var: Scalar, aniso: Scalar) -> Kernels:
    """Draw every cell's kernels: centres uniform in the cell, pulled towards the point by `pull` (γ)."""
    lo, hi = min(jmin, jmax), max(jmin, jmax)
    size = max(hi, 1)
    n = len(cells.point)
    count = lo + torch.floor((hi - lo) * cells.draw(SALT_KERNEL_COUNT, 1))
    u = cells.draw(SALT_KERNEL, KERNEL_DRAWS * size).view(n, size, KERNEL_DRAWS)
    half = cells.half[:, None]
    centre = cells.centre[:, None] + CENTRE_REACH * half * (2 * u[..., 0:2] - 1)
    centre = pull * cells.point[:, None] + (1 - pull) * centre
    theta = orientation * math.pi * (2 * u[..., 2] - 1)
    c, s, squash = torch.cos(theta), torch.sin(theta), 2.0 ** -aniso
    a00, a01 = c / half[..., 0], -s / half[..., 1]
    a10, a11 = squash * s / half[..., 0], squash * c / half[..., 1]
    missing = torch.arange(size, device=u.device) >= count
    b0 = torch.where(missing, INACTIVE_OFFSET, -(a00 * centre[..., 0] + a01 * centre[..., 1]))
    b1 = -(a10 * centre[..., 0] + a11 * centre[..., 1])
    sigma = torch.where(missing, 1.0, sigcos * (1 + u[..., 3] * sigcos_var))  # > 0, so missing ones vanish
    v = 2 * u[..., 5] - 1
    amplitude = torch.sign(v) * (0.25 + 0.75 * v.abs())
    return Kernels(torch.stack([a00, a01, b0, a10, a11, b1, sigma, amplitude, u[..., 4]]), count[:, 0].long())


def kernel_terms(x: torch.Tensor, rows: torch.Tensor, kernels: Kernels, shape: FeatureShape
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Stripe profile ff, envelope, radius r and sigma of every kernel of the kept cells, (P, K, J).

    x: (P, 2) lattice points; rows: (P, K) table rows of the kept cells.
    """
    px, py = x[:, 0, None, None], x[:, 1, None, None]
    dx = kernels.gather("a00", rows) * px + kernels.gather("a01", rows) * py + kernels.gather("b0", rows)
    dy = kernels.gather("a10", rows) * px + kernels.gather("a11", rows) * py + kernels.gather("b1", rows)
    r = blend_norm(dx, dy, shape.norm)
    if shape.frequency:
        band = torch.sqrt(shape.curvature ** 2 * dx * dx + dy * dy)
        ff = power(0.5 + 0.5 * torch.cos(math.pi * shape.frequency * band), 1.0 / (shape.thickness + 1e-4))
    else:
        ff = torch.ones_like(r)
    sigma = kernels.gather("sigma", rows)
    return ff, torch.exp(-r * sigma / shape.footprint), r, sigma


def apply_phase(f: torch.Tensor, phase: Scalar) -> torch.Tensor:
    """F·cos²ψ + (1 − F)·sin²ψ with ψ = phase·π/2: phase 1 inverts the feature."""
    if shortcut(phase, 0.0):
        return f
    c2 = cos(phase * math.pi / 2) ** 2
    return f * c2 + (1 - f) * (1 - c2)


def windowed_features(mode: int, x: torch.Tensor, pixel: torch.Tensor, rows: torch.Tensor, kernels: Kernels,
                      shape: FeatureShape, jmax: int, phase: Scalar) -> torch.Tensor:
    """F (M,) of the windowed modes 1 (random-sign sum) and 2 (positive sum) for M (pixel, cell)
    pairs: lattice points x[pixel] (x: (P, 2), pixel: (M,)) and cells at table rows (M,).

    Only the kernels a cell has are evaluated (`Kernels.active`, a flat list: a cell with fewer
    than J costs less), and each kernel's stripe profile and envelope are one exponential,
    e^{log(½ + ½·cos(…))/τ − r·σ/F}.
    """
    owner, (a00, a01, b0, a10, a11, b1, sigma, amplitude, _) = kernels.active(rows)
    at = pixel.index_select(0, owner)
    px, py = x[:, 0].index_select(0, at), x[:, 1].index_select(0, at)
    dx = a00 * px + a01 * py + b0
    dy = a10 * px + a11 * py + b1
    exponent = -blend_norm(dx, dy, shape.norm) * sigma / shape.footprint
    if shape.frequency:
        band = torch.sqrt(shape.curvature ** 2 * dx * dx + dy * dy)
        profile = 0.5 + 0.5 * torch.cos(math.pi * shape.frequency * band)
        exponent = exponent + log_power(profile, 1.0 / (shape.thickness + 1e-4))
    term = torch.exp(exponent)
    if mode == 1:
        f = 0.5 + 0.5 * torch.zeros(len(rows), dtype=term.dtype, device=term.device).index_add(0, owner,
                                                                                               term * amplitude)
    else:
        f = torch.zeros(len(rows), dtype=term.dtype, device=term.device).index_add(0, owner, term) / max(jmax // 2, 1)
    return apply_phase(f, phase)


def unwindowed_feature(mode: int, ff: torch.Tensor, envelope: torch.Tensor, r: torch.Tensor, sigma: torch.Tensor,
                       prior: torch.Tensor, footprint: float, phase: Scalar) -> torch.Tensor:
    """The pixel value (P,) of modes 3 (bombing) and 4 (max), which ignore the window.

    Bombing: among kernels with r < F/σ and ff > ½, the one with the highest prior sets the value
    2·(ff − ½)·envelope (0 where none qualifies). Max: the largest ff·envelope.
    """
    if mode == 3:
        eligible = (r * sigma < footprint) & (ff > 0.5)
        score = torch.where(eligible, prior, torch.full_like(r, -1.0)).flatten(1)
        best = score.argmax(1, keepdim=True)
        value = (2 * (ff - 0.5) * envelope).flatten(1).gather(1, best)[:, 0]
        f = torch.where(score.gather(1, best)[:, 0] >= 0, value, torch.zeros_like(value))
    else:
        f = (ff * envelope).flatten(1).amax(1)
    return apply_phase(f, phase)
