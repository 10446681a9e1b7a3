"""PPTBF turbulence: the image position displaced by four octaves of tileable value noise.

u'_x = u_x + a·Σ_o g^o·N_o(u), likewise for y with other lattice values, where octave o has
round(f·zoom·2^{o−1}) noise cells per image. The whole number of noise cells keeps the noise
periodic on the image torus (frequency 0 gives a constant, i.e. a shift).
"""

from __future__ import annotations

import numpy as np
import torch

from ...hashing import hash_uniform
from .cells import take
from .scalars import Scalar, constant_in, plain, shortcut

SALT_NOISE = 501
OCTAVES = 4


def value_noise(u: torch.Tensor, cells: int, seed: int, salts: tuple[int, ...]) -> torch.Tensor:
    """Smooth periodic value noise in [−1, 1] at image positions u (P, 2), `cells` lattice cells per
    image, one field per salt (P, len(salts)): the fields share their cell lookup and weights."""
    if cells == 0:
        value = [2.0 * float(hash_uniform(seed, SALT_NOISE, salt, 0, 0)) - 1.0 for salt in salts]
        return torch.tensor(value, device=u.device).expand(len(u), -1)
    grid = torch.arange(cells)
    lattice = np.stack([hash_uniform(seed, SALT_NOISE, salt, grid[None, :].numpy(), grid[:, None].numpy())
                        for salt in salts], -1)  # [iy, ix, salt]
    lattice = torch.as_tensor(2.0 * lattice - 1.0, dtype=torch.float32, device=u.device).flatten(0, 1)
    t = u * cells
    i = torch.floor(t)
    f = t - i
    w = f * f * (3.0 - 2.0 * f)
    i = i.to(torch.int64)
    x0, y0 = torch.remainder(i[:, 0], cells), torch.remainder(i[:, 1], cells)
    x1, y1 = torch.remainder(x0 + 1, cells), torch.remainder(y0 + 1, cells)
    v00, v10 = take(lattice, y0 * cells + x0), take(lattice, y0 * cells + x1)
    v01, v11 = take(lattice, y1 * cells + x0), take(lattice, y1 * cells + x1)
    wx, wy = w[:, :1], w[:, 1:]
    bottom = v00 + wx * (v10 - v00)
    top = v01 + wx * (v11 - v01)
    return bottom + wy * (top - bottom)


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
        shift = shift + weight * value_noise(u, cells, seed, (2 * octave, 2 * octave + 1))
    return torch.remainder(u + constant_in(frequency, shift), 1.0)
