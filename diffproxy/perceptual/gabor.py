"""A weight-free texture descriptor: a five-octave pyramid of oriented Gabor responses.

An offline fallback candidate that needs no learned or random weights at all. Level l (1…5)
looks at the image low-passed and subsampled by 2^(l-1) (by cropping its spectrum, so it stays
exact and tileable) and filters it in the Fourier domain with 8 orientations × 2 wavelengths
(4 and 4√2 px) of complex Gabor filters (Gaussian bumps of relative bandwidth 0.3). It fills the
VGG layer names so that the perceptual loss runs unchanged:

- `relu{l}_1`: the half-wave rectified even and odd responses (±), plus the rectified (±) colour
  channels at that level: Grams of these are second-order oriented-band statistics, in the spirit
  of Portilla & Simoncelli (2000);
- `relu{l}_2`: the phase-invariant local energy √(even² + odd²) plus the same colour channels,
  for the spatially aligned feature loss.

Each channel group is scaled to unit RMS on the calibration textures, as the random VGG is.
"""

from __future__ import annotations

import math
from functools import lru_cache

import torch
import torch.nn.functional as F
from torch import Tensor

from .backbone import Backbone
from .calibration import calibration_images

LEVELS = 5
ORIENTATIONS = 8
WAVELENGTHS_PX = (4.0, 4.0 * math.sqrt(2.0))
RELATIVE_BANDWIDTH = 0.3
ENERGY_EPS = 1e-6


@lru_cache(maxsize=64)
def gabor_spectra(h: int, w: int) -> Tensor:
    """[ORIENTATIONS·len(WAVELENGTHS_PX), h, w] one-sided Gaussian pass-bands on the FFT grid.

    Cached per size: the optimiser asks for the same few sizes at every step. Values below
    e^-30 are set to exactly zero, so no denormal floats slow down the products.
    """
    fy = torch.fft.fftfreq(h)[:, None]
    fx = torch.fft.fftfreq(w)[None, :]
    bands = []
    for k in range(ORIENTATIONS):
        theta = math.pi * k / ORIENTATIONS
        for wavelength in WAVELENGTHS_PX:
            f0 = 1.0 / wavelength
            sigma = RELATIVE_BANDWIDTH * f0
            exponent = ((fx - f0 * math.cos(theta)) ** 2 + (fy - f0 * math.sin(theta)) ** 2) / (2.0 * sigma**2)
            band = torch.where(exponent < 30.0, torch.exp(-exponent), torch.zeros(()))
            band[0, 0] = 0.0
            bands.append(band)
    return torch.stack(bands)


def crop_spectrum(spec: Tensor, h: int, w: int) -> Tensor:
    """Keep the h×w lowest frequencies of an FFT: an ideal, periodic low-pass-and-subsample."""
    def keep(n: int, m: int) -> Tensor:
        return torch.cat([torch.arange(0, (m + 1) // 2), torch.arange(n - m // 2, n)]).to(spec.device)

    big_h, big_w = spec.shape[-2:]
    sub = spec.index_select(-2, keep(big_h, h)).index_select(-1, keep(big_w, w))
    return sub * (h * w / (big_h * big_w))


class GaborPyramid(Backbone):
    """Multi-scale oriented-band descriptor with the VGG layer names (see the module docstring)."""

    NAME = "gabor-pyramid"

    def __init__(self) -> None:
        super().__init__(self.NAME, [f"relu{l}_{i}" for l in range(1, LEVELS + 1) for i in (1, 2)])
        # gains[level] = (rectified responses, energy, colour), set to unit RMS on calibration data
        self.register_buffer("gains", torch.ones(LEVELS, 3), persistent=False)
        with torch.no_grad():
            responses = self._responses(self.normalise(calibration_images()), LEVELS)
            for level, groups in enumerate(responses):
                self.gains[level] = torch.stack([g.square().mean().sqrt().clamp_min(1e-12) for g in groups]).reciprocal()

    def _responses(self, x: Tensor, levels: int) -> list[tuple[Tensor, Tensor, Tensor]]:
        """Per level: (rectified even/odd responses, local energy, rectified colour), ungained."""
        big_h, big_w = x.shape[-2:]
        spec = torch.fft.fft2(x.mean(dim=1, keepdim=True))
        out = []
        for level in range(levels):
            h, w = max(big_h >> level, 1), max(big_w >> level, 1)
            band = torch.fft.ifft2(crop_spectrum(spec, h, w) * gabor_spectra(h, w).to(x.device))
            even, odd = band.real, band.imag
            rectified = torch.cat([F.relu(even), F.relu(-even), F.relu(odd), F.relu(-odd)], dim=1)
            energy = torch.sqrt(even.square() + odd.square() + ENERGY_EPS)
            colour = F.adaptive_avg_pool2d(x, (h, w))
            out.append((rectified, energy, torch.cat([F.relu(colour), F.relu(-colour)], dim=1)))
        return out

    def extract(self, x: Tensor, layers: tuple[str, ...]) -> dict[str, Tensor]:
        if not layers:
            return {}
        levels = max(int(layer[4]) for layer in layers)
        out = {}
        for level, (rectified, energy, colour) in enumerate(self._responses(x, levels), start=1):
            gain = self.gains[level - 1]
            colour = colour * gain[2]
            out[f"relu{level}_1"] = torch.cat([rectified * gain[0], colour], dim=1)
            out[f"relu{level}_2"] = torch.cat([energy * gain[1], colour], dim=1)
        return {layer: out[layer] for layer in layers}
