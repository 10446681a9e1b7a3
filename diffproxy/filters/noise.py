"""Fixed noise sources: perlin, fractal clouds (fBm), white noise, cells (Worley), linear gradient.

They give graphs realistic texture but are not optimised (`optimizable=False`): a seed picks the
pattern. Each lives on the torus: lattice values are periodic in the cell count, and random numbers
come from `hash_uniform` keyed by (seed, noise kind, cell index), so a noise tiles, does not depend
on the resolution it is rendered at, and changes only where its cells change.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from ..errors import ParamError
from ..hashing import hash_uniform
from ..params import ParamSpace
from .registry import FilterDef, choice_param, float_param, int_param, register, seed_param
from .tensors import Scalar, source_like

# Keys that keep the random streams of the different noises apart.
_PERLIN, _CELLS, _WHITE, _PHASE = 1, 2, 3, 4
# 2-D gradient noise with unit gradients stays within ±√½; this maps that span onto [0, 1].
_PERLIN_GAIN = math.sqrt(0.5)
CELL_MODES = ("distance", "edges")
DIRECTIONS = ("horizontal", "vertical", "diagonal", "antidiagonal")
SHAPES = ("triangle", "sawtooth")


def _like(dtype: torch.dtype | None, device: torch.device | str | None) -> dict:
    return {"dtype": dtype or torch.get_default_dtype(), "device": device}


def _cell_coords(res: int, cells: int, **like) -> tuple[Tensor, Tensor]:
    """Integer cell index and fraction inside the cell for each pixel centre along one axis."""
    t = (torch.arange(res, **like) + 0.5) * (cells / res)
    i = torch.floor(t)
    return i.long() % cells, t - i


def _lattice(seed: int, *keys: int, cells: int, **like) -> Tensor:
    """A [cells, cells] table of uniform numbers, indexed [row, column]."""
    i = np.arange(cells)
    return torch.as_tensor(hash_uniform(seed, *keys, i[:, None], i[None, :]), **like)


def _fade(t: Tensor) -> Tensor:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def gradient_noise(res: int, cells: int, seed: int, octave: int = 0, **like) -> Tensor:
    """Periodic 2-D Perlin gradient noise with `cells` lattice cells per side, [res, res] in ±√½."""
    angle = 2.0 * math.pi * _lattice(seed, _PERLIN, octave, cells=cells, **like)
    gx, gy = torch.cos(angle), torch.sin(angle)
    ix, fx = _cell_coords(res, cells, **like)
    iy, fy = _cell_coords(res, cells, **like)
    fx, fy = fx[None, :], fy[:, None]

    def corner(dy: int, dx: int) -> Tensor:
        r, c = ((iy + dy) % cells)[:, None], ((ix + dx) % cells)[None, :]
        return gx[r, c] * (fx - dx) + gy[r, c] * (fy - dy)

    u, v = _fade(fx), _fade(fy)
    top = torch.lerp(corner(0, 0), corner(0, 1), u)
    bottom = torch.lerp(corner(1, 0), corner(1, 1), u)
    return torch.lerp(top, bottom, v)


def perlin(res: int, scale: int = 4, seed: int = 0, dtype: torch.dtype | None = None,
           device: torch.device | str | None = None) -> Tensor:
    """Perlin noise in [0, 1] with `scale` cells per side: [1, 1, res, res]."""
    n = gradient_noise(res, scale, seed, **_like(dtype, device))
    return (0.5 + n / (2.0 * _PERLIN_GAIN)).clamp(0.0, 1.0)[None, None]


def clouds(res: int, scale: int = 4, octaves: int = 6, roughness: Scalar = 0.5, seed: int = 0,
           dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> Tensor:
    """Fractal clouds: a weighted sum of Perlin octaves of doubling frequency, octave i weighing
    roughness^i, divided by the weights' L2 norm so the contrast matches one octave's whatever the
    roughness. Octaves finer than 2 pixels are left out (they would only alias), which is what a
    higher-resolution render would average to. Returns [B|1, 1, res, res]."""
    like = _like(dtype, device)
    freqs = [scale * 2**i for i in range(octaves) if i == 0 or scale * 2**i <= res / 2]
    stack = torch.stack([gradient_noise(res, f, seed, octave=i, **like) for i, f in enumerate(freqs)])
    r = torch.as_tensor(roughness, **like).reshape(-1, 1)
    weights = r ** torch.arange(len(freqs), **like)
    weights = weights / weights.norm(dim=1, keepdim=True)
    n = torch.einsum("bo,ohw->bhw", weights, stack)
    return (0.5 + n / (2.0 * _PERLIN_GAIN)).clamp(0.0, 1.0)[:, None]


def white_noise(res: int, scale: int = 256, seed: int = 0, dtype: torch.dtype | None = None,
                device: torch.device | str | None = None) -> Tensor:
    """Independent uniform values on a `scale` × `scale` grid (one per pixel at res = scale)."""
    i = np.floor((np.arange(res) + 0.5) * (scale / res)).astype(np.int64)
    return torch.as_tensor(hash_uniform(seed, _WHITE, i[:, None], i[None, :]), **_like(dtype, device))[None, None]


def cells(res: int, scale: int = 8, jitter: Scalar = 1.0, mode: str = "distance", seed: int = 0,
          dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> Tensor:
    """Worley cells: one feature point per cell of a `scale` × `scale` grid, moved off the cell
    centre by up to ±jitter/2. `distance` is the distance to the nearest point (F1, in cell units),
    `edges` is F2 − F1 (dark along the borders between cells); both clamped to [0, 1]."""
    if mode not in CELL_MODES:
        raise ParamError(f"cells: mode '{mode}' is not one of {list(CELL_MODES)}")
    like = _like(dtype, device)
    j = torch.as_tensor(jitter, **like).reshape(-1, 1, 1)
    off_x = _lattice(seed, _CELLS, 0, cells=scale, **like) - 0.5
    off_y = _lattice(seed, _CELLS, 1, cells=scale, **like) - 0.5
    ix, fx = _cell_coords(res, scale, **like)
    iy, fy = _cell_coords(res, scale, **like)
    dists = []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            r, c = ((iy + dy) % scale)[:, None], ((ix + dx) % scale)[None, :]
            px = dx + 0.5 + j * off_x[r, c] - fx[None, None, :]
            py = dy + 0.5 + j * off_y[r, c] - fy[None, :, None]
            dists.append((px * px + py * py).clamp_min(1e-12).sqrt())
    nearest = torch.stack(dists).topk(2, dim=0, largest=False).values
    out = nearest[0] if mode == "distance" else nearest[1] - nearest[0]
    return out.clamp(0.0, 1.0)[:, None]


def linear_gradient(res: int, tiling: int = 1, direction: str = "horizontal", shape: str = "triangle",
                    seed: int = 0, dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> Tensor:
    """A ramp repeated `tiling` times along a direction that maps the torus to itself. `triangle`
    rises and falls (seamless); `sawtooth` rises and jumps back (periodic, with the jump on the
    border). Seed 0 starts the ramp at the border; other seeds shift it by a random phase."""
    if direction not in DIRECTIONS:
        raise ParamError(f"linear_gradient: direction '{direction}' is not one of {list(DIRECTIONS)}")
    if shape not in SHAPES:
        raise ParamError(f"linear_gradient: shape '{shape}' is not one of {list(SHAPES)}")
    t = (torch.arange(res, **_like(dtype, device)) + 0.5) / res
    x, y = t[None, :], t[:, None]
    u = {"horizontal": x + 0 * y, "vertical": y + 0 * x, "diagonal": x + y, "antidiagonal": x - y}[direction]
    phase = float(hash_uniform(seed, _PHASE)) if seed else 0.0
    f = torch.remainder(tiling * u + phase, 1.0)
    return (f if shape == "sawtooth" else 1.0 - (2.0 * f - 1.0).abs())[None, None]


def _source(name: str, space: tuple, fn, doc: str) -> None:
    register(FilterDef(name=name, inputs=(), optional=(), space=ParamSpace(space + (seed_param(),)), fn=fn,
                       optimizable=False, doc=doc))


_source("perlin", (int_param("scale", 1, 64, 4, doc="lattice cells per side"),),
        lambda x, p, res: perlin(res, p["scale"], p["seed"], **source_like(p)),
        "Perlin gradient noise")
_source("clouds", (
    int_param("scale", 1, 32, 4, doc="cells per side of the coarsest octave"),
    int_param("octaves", 1, 10, 6),
    float_param("roughness", 0.0, 1.0, 0.5, doc="weight ratio between successive octaves"),
), lambda x, p, res: clouds(res, p["scale"], p["octaves"], p["roughness"], p["seed"], **source_like(p, ("roughness",))),
    "fractal sum of Perlin octaves (fBm)")
_source("white_noise", (int_param("scale", 1, 4096, 256, doc="values per side"),),
        lambda x, p, res: white_noise(res, p["scale"], p["seed"], **source_like(p)),
        "independent uniform values on a grid")
_source("cells", (
    int_param("scale", 1, 64, 8, doc="cells per side"),
    float_param("jitter", 0.0, 1.0, 1.0, doc="how far feature points leave the cell centre"),
    choice_param("mode", CELL_MODES, "distance"),
), lambda x, p, res: cells(res, p["scale"], p["jitter"], CELL_MODES[p["mode"]], p["seed"], **source_like(p, ("jitter",))),
    "Worley cellular noise")
_source("linear_gradient", (
    int_param("tiling", 1, 16, 1, doc="repeats across the image"),
    choice_param("direction", DIRECTIONS, "horizontal"),
    choice_param("shape", SHAPES, "triangle"),
), lambda x, p, res: linear_gradient(res, p["tiling"], DIRECTIONS[p["direction"]], SHAPES[p["shape"]], p["seed"],
                                     **source_like(p)),
    "tileable ramp")
