"""Independent judges of a result against a photo: measures the optimiser never sees.

Why: the optimiser's own loss (random-weight VGG features and Grams) is also what the recovery
benchmark reports, so a method can win by exploiting that loss (speckle that scores well, the wrong
colour). These judges are held out: colour as CIE76 ΔE of the Lab means and of the Lab standard
deviations, scale as the distance of radially averaged log power spectra, structure as the distance
of log power spectra in half-octave radius × angle cells (of the candidates measured, the one that
ordered a small validation set with known answers best, `benchmarks/judge_validation.py`; chosen on
that set, so its score there is in-sample), texture as a Gram distance under another
random VGG (seed 1, max pooling: neither the optimiser's seed nor its pooling), and, for synthetic
targets, the share of integer parameters found exactly.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from .colour import lab_moments, srgb_to_lab
from .errors import ImageError
from .graph import Graph
from .perceptual import PerceptualLoss, STYLE_LAYERS, build_fallback

JUDGE_BACKBONE = "vgg19-random-maxpool-seed1"
JUDGE_SCALES = (1.0, 0.5)


def _check_pair(x: Tensor, target: Tensor, what: str) -> None:
    if x.ndim != 4 or target.ndim != 4 or x.shape[-2:] != target.shape[-2:]:
        raise ImageError(f"{what} compares [B, C, H, W] images of one size, got {tuple(x.shape)} and "
                         f"{tuple(target.shape)}")


def colour_delta_e(x: Tensor, target: Tensor) -> tuple[Tensor, Tensor]:
    """CIE76 ΔE (Euclidean in Lab) of the per-channel Lab means, and of the Lab standard deviations [B]."""
    xm, xs = lab_moments(x)
    tm, ts = lab_moments(target)
    return (xm - tm).norm(dim=1), (xs - ts).norm(dim=1)


def windowed_lightness(img: Tensor, what: str) -> Tensor:
    """L/100 of a square sRGB batch, mean removed and Hann-windowed [B, H, W]: the window keeps a
    photo's non-periodic borders from adding a cross to its spectrum."""
    lum = srgb_to_lab(img)[:, 0] / 100.0
    h, w = lum.shape[-2:]
    if h != w or h < 8:
        raise ImageError(f"{what} needs square images of at least 8², got {h}×{w}")
    window = torch.hann_window(h, periodic=False, dtype=img.dtype, device=img.device)
    return (lum - lum.mean(dim=(1, 2), keepdim=True)) * (window[:, None] * window[None, :])


def radial_log_spectrum(img: Tensor) -> Tensor:
    """Radially averaged log10 power spectrum of the lightness (L/100, Hann-windowed, mean removed) [B, R/2].

    Bin k averages the frequencies of radius in [k + 0.5, k + 1.5) cycles per image (DC left out)."""
    lum = windowed_lightness(img, "the spectrum judge")
    h, w = lum.shape[-2:]
    power = torch.fft.fft2(lum).abs().square() / (h * w)
    f = torch.fft.fftfreq(h, d=1.0 / h, device=img.device)
    radius = torch.sqrt(f[:, None] ** 2 + f[None, :] ** 2).round().long()
    bins = h // 2
    keep = (radius >= 1) & (radius <= bins)
    idx = (radius[keep] - 1).expand(power.shape[0], -1)
    sums = torch.zeros(power.shape[0], bins, dtype=power.dtype, device=img.device).scatter_add_(1, idx, power[:, keep])
    counts = torch.bincount(radius[keep] - 1, minlength=bins).to(power.dtype)
    return torch.log10(sums / counts + 1e-10)


def spectrum_distance(x: Tensor, target: Tensor) -> Tensor:
    """Mean absolute difference of the radially averaged log10 power spectra [B] (decades)."""
    _check_pair(x, target, "spectrum_distance")
    return (radial_log_spectrum(x) - radial_log_spectrum(target)).abs().mean(dim=1)


def polar_log_spectrum(img: Tensor, angles: int = 8) -> tuple[Tensor, Tensor]:
    """Log10 power of the lightness in radius × angle cells [B, R, A] and which cells hold a frequency [R, A].

    Radii in half-octave bands from 1 cycle per image up to (not including) the Nyquist radius h/2,
    so that each scale counts as much as another (the radial spectrum's linear bins give the finest
    octave half of all its weight, and that is where speckle, sensor noise and JPEG put their power);
    where h/2 is not a power of √2 the last band is the partial one that ends at h/2. Band b holds
    the integer frequencies with 2^b ≤ fx² + fy² < 2^(b+1), compared exactly as integers, so that
    (±1, ±1) is in band 1. Angles over [0°, 180°): every frequency is folded onto the upper
    half-plane (its partner −f carries the same power), so a pattern turned by 90° moves its power
    and f and −f share a cell. A cell that no frequency falls in (some angles of the coarsest bands)
    is left out."""
    lum = windowed_lightness(img, "the polar spectrum judge")
    h = lum.shape[-1]
    power = torch.fft.fft2(lum).abs().square() / (h * h)
    f = torch.fft.fftfreq(h, d=1.0 / h, device=img.device).round().long()
    fy, fx = f[:, None].expand(h, h), f[None, :].expand(h, h)
    r2 = fx**2 + fy**2
    nyquist2 = (h // 2) ** 2
    bands = (nyquist2 - 1).bit_length()                             # 2^bands ≥ (h/2)² > 2^(bands-1)
    edges = 2 ** torch.arange(bands + 1, device=img.device)
    band = torch.bucketize(r2, edges, right=True) - 1               # 2^band ≤ r² < 2^(band+1)
    lower = (fy < 0) | ((fy == 0) & (fx < 0))
    ux, uy = torch.where(lower, -fx, fx), torch.where(lower, -fy, fy)
    angle = torch.atan2(uy.double(), ux.double())                   # [0, π)
    sector = torch.clamp(torch.floor(angle / math.pi * angles + 1e-9).long(), max=angles - 1)
    keep = (r2 >= 1) & (r2 < nyquist2)
    cell = (band * angles + sector)[keep]
    sums = torch.zeros(power.shape[0], bands * angles, dtype=power.dtype, device=img.device)
    sums = sums.scatter_add_(1, cell.expand(power.shape[0], -1), power[:, keep])
    counts = torch.bincount(cell, minlength=bands * angles).to(power.dtype)
    filled = counts > 0
    mean = sums / counts.clamp_min(1)
    return torch.log10(mean + 1e-10).view(-1, bands, angles), filled.view(bands, angles)


def polar_spectrum_distance(x: Tensor, target: Tensor) -> Tensor:
    """Mean absolute difference of the polar log10 spectra over the filled cells [B] (decades)."""
    _check_pair(x, target, "polar_spectrum_distance")
    a, filled = polar_log_spectrum(x)
    b, _ = polar_log_spectrum(target)
    return (a - b).abs()[:, filled].mean(dim=1)


class HeldOutJudge:
    """Gram (style) distance under a backbone the optimiser does not use, at two scales."""

    def __init__(self, backbone: str = JUDGE_BACKBONE, device: str | torch.device = "cpu",
                 scales: tuple[float, ...] = JUDGE_SCALES) -> None:
        self.loss = PerceptualLoss(build_fallback(backbone).to(device), feature_layers=(), style_layers=STYLE_LAYERS,
                                   scales=scales)
        self.name = backbone

    @torch.no_grad()
    def __call__(self, x: Tensor, target: Tensor) -> Tensor:
        """Per-sample style distance [B] (≈ 1 between unrelated textures, by calibration)."""
        _check_pair(x, target, "the held-out judge")
        return self.loss(x, target, reduction="none")["style"]


def optimised_ints(graph: Graph) -> list[tuple[str, str]]:
    """(node, parameter) of every integer generator parameter the graph optimises: what `ints_exact` scores."""
    return [(nid, name) for nid in graph.generator_nodes() for name in graph.params(nid)
            if graph.nodes[nid].space[name].kind == "int" and name in graph.nodes[nid].optimize]


def ints_exact(graph: Graph, found: dict, truth: dict) -> float | None:
    """The share of the generators' optimised integer parameters whose `found` value is the truth's."""
    hits = [found[nid][name] == truth[nid][name] for nid, name in optimised_ints(graph)]
    return sum(hits) / len(hits) if hits else None
