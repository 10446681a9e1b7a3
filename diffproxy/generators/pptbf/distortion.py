"""PPTBF turbulence: the image position displaced by four octaves of tileable value noise.

u'_x = u_x + a·Σ_o g^o·N_o(u), likewise for y with other lattice values, where octave o has
round(f·zoom·2^{o−1}) noise cells per image. The whole number of noise cells keeps the noise
periodic on the image torus (frequency 0 gives a constant, i.e. a shift).
"""

from __future__ import annotations

import torch

from ...hashing import hash_uniform
from .scalars import Scalar, constant_in, plain, shortcut

SALT_NOISE = 501
OCTAVES = 4


def value_noise(u: torch.Tensor, cells: int, seed: int, salt: int) -> torch.Tensor:
    """Smooth periodic value noise in [−1, 1] at image positions u (P, 2), `cells` lattice cells per image."""
    if cells == 0:
        value = 2.0 * float(hash_uniform(seed, SALT_NOISE, salt, 0, 0)) - 1.0
        return torch.full(u.shape[:1], value, device=u.device)
    grid = torch.arange(cells)
    lattice = hash_uniform(seed, SALT_NOISE, salt, grid[None, :].numpy(), grid[:, None].numpy())  # [iy, ix]
    lattice = torch.as_tensor(2.0 * lattice - 1.0, dtype=torch.float32, device=u.device).flatten()
    t = u * cells
    i = torch.floor(t)
    f = t - i
    w = f * f * (3.0 - 2.0 * f)
    i = i.to(torch.int64)
    x0, y0 = torch.remainder(i[:, 0], cells), torch.remainder(i[:, 1], cells)
    x1, y1 = torch.remainder(x0 + 1, cells), torch.remainder(y0 + 1, cells)
    v00, v10 = lattice[y0 * cells + x0], lattice[y0 * cells + x1]
    v01, v11 = lattice[y1 * cells + x0], lattice[y1 * cells + x1]
    bottom = v00 + w[:, 0] * (v10 - v00)
    top = v01 + w[:, 0] * (v11 - v01)
    return bottom + w[:, 1] * (top - bottom)


def distort(u: torch.Tensor, amplitude: Scalar, gain: Scalar, frequency: Scalar, zoom: Scalar, seed: int
            ) -> torch.Tensor:
    """Image positions u (P, 2) after turbulence, wrapped onto the torus [0, 1)².

    The noise cell counts are whole numbers, so frequency and zoom act piecewise-constantly.
    """
    shift = torch.zeros_like(u)
    for octave in range(OCTAVES):
        weight = amplitude * gain ** octave if octave else amplitude
        if shortcut(weight, 0.0):
            break
        cells = int(round(plain(frequency) * plain(zoom) * 2.0 ** (octave - 1)))
        for axis in range(2):
            shift[:, axis] += weight * value_noise(u, cells, seed, 2 * octave + axis)
    return torch.remainder(u + constant_in(frequency, shift), 1.0)
