"""Scratches: N random wobbly polyline splines drawn as tapered lines and combined with max.

A model of the Substance Scratches Generator (its documented parameters and behaviour). Spline `i` draws all
its random numbers from `hash_uniform(seed, i, salt)`, so adding splines never moves the ones that
are already there. Lengths and widths are image fractions and each spline is a smooth tapered
profile whose width never drops below one pixel (its amplitude is scaled down instead, so the ink
per unit length is the same at every resolution): this is the analytic anti-aliasing that makes a
512² render box-downsample onto the 128² one. Images under 256² are drawn at 256² or more and
box-filtered down (see `MIN_RASTER_RES`).

Rasterisation gathers per segment instead of per pixel: every segment only evaluates the pixels of
its own bounding box (in unwrapped coordinates, wrapped onto the torus when scattered), and a
scatter-max combines them. The cost is the covered area, not pixels × segments.

The exact torch version (`render_torch`) shares the spline formula and the segment profile; the
random numbers stay numpy hashes of the spline index, and a batch's segments, whatever their
counts, are rasterised together. The image is smooth in every continuous parameter except where
the max switches between overlapping lines (kinks, no jumps); the counts stay discrete.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np
import torch

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator
from ..hashing import hash_uniform
from .shapes import array_module, lower_bound
from .torch_params import ParamGroup

# Salts of the per-spline random numbers; each quantity owns one stream.
_CX, _CY, _ANGLE, _LENGTH, _WIDTH, _LUM, _DISTORT, _PHASE1, _PHASE2 = range(9)
_N_SALTS = _PHASE2 + 1

WIDTH_UNIT = 0.01
"""Full line width, as a fraction of the image, of `width` = 1 (2.56 px at 256²)."""

MAX_WOBBLE = 0.15
"""Lateral displacement, as a fraction of the spline length, at `distortion` = 1."""

MIN_RASTER_RES = 256
"""Smaller images are drawn at an integer multiple of their size ≥ this and box-filtered down: lines
thinner than a coarse pixel would otherwise be widened to one pixel and lose more ink where they
cross (the max keeps only one of them)."""

_CHUNK_ELEMENTS = 1 << 20
"""Pixels evaluated per vectorised step; bounds memory, not results."""

TORCH_CHUNK_ELEMENTS = 1 << 16
"""The same for the torch version, smaller: its chain of elementwise ops is bound by memory
traffic, so a chunk's intermediates should stay in cache."""


def _space() -> ParamSpace:
    f = "float"
    return ParamSpace((
        ParamSpec("spline_number", "int", 1, 512, 48, mean=40, std=30, artist_low=8, artist_high=128,
                  doc="number of scratches"),
        ParamSpec("max_segments", "int", 2, 256, 12, mean=12, std=8, artist_low=4, artist_high=32,
                  doc="straight pieces of every spline (the polyline resolution of its wobble)"),
        ParamSpec("rotation", f, 0.0, 1.0, 0.125, mean=0.5, std=0.4, doc="main direction, in turns"),
        ParamSpec("rotation_random", f, 0.0, 1.0, 0.15, mean=0.2, std=0.3,
                  doc="direction spread (1 = every direction)"),
        ParamSpec("scale", f, 0.0, 1.0, 0.3, mean=0.3, std=0.15, artist_low=0.05, artist_high=0.8,
                  doc="spline length as a fraction of the image"),
        ParamSpec("scale_random", f, 0.0, 1.0, 0.5, mean=0.5, std=0.3, doc="length spread"),
        ParamSpec("distortion", f, 0.0, 1.0, 0.2, mean=0.2, std=0.2, artist_low=0.0, artist_high=0.6,
                  doc="lateral wobble amplitude"),
        ParamSpec("distortion_random", f, 0.0, 1.0, 0.5, mean=0.5, std=0.3, doc="wobble amplitude spread"),
        ParamSpec("distortion_frequency", f, 0.0, 1.0, 0.3, mean=0.3, std=0.25,
                  doc="wobble frequency (0.5 to 4.5 waves along a spline)"),
        ParamSpec("width", f, 0.0, 2.0, 0.8, mean=0.8, std=0.4, artist_low=0.2, artist_high=1.6,
                  doc=f"line width in units of {WIDTH_UNIT} of the image"),
        ParamSpec("width_random", f, 0.0, 1.0, 0.5, mean=0.5, std=0.3, doc="width spread"),
        ParamSpec("position_random", f, 0.0, 1.0, 1.0, mean=0.9, std=0.2, artist_low=0.3, artist_high=1.0,
                  doc="placement spread (low = clustered at the centre)"),
        ParamSpec("luminance_random", f, 0.0, 1.0, 0.3, mean=0.3, std=0.25, doc="per-spline luminance spread"),
    ))


@dataclass(frozen=True)
class Segments:
    """Straight pieces of every spline, in unwrapped image-fraction coordinates.

    `a`, `b`: end points (S, 2) as (x, y); `ta`, `tb`: position along the spline in [0, 1];
    `half_width`: the spline's half width at its middle; `luminance`: its peak value. Numpy arrays
    for `render`, tensors for `render_torch`.
    """

    a: np.ndarray | torch.Tensor
    b: np.ndarray | torch.Tensor
    ta: np.ndarray | torch.Tensor
    tb: np.ndarray | torch.Tensor
    half_width: np.ndarray | torch.Tensor
    luminance: np.ndarray | torch.Tensor


def spline_draws(n: int, seed: int) -> np.ndarray:
    """The random numbers of splines 0 … n−1: (salts, n, 1), one row per quantity's stream."""
    return hash_uniform(seed, np.arange(n)[None, :, None], np.arange(_N_SALTS)[:, None, None])


def spline_polylines(p: Mapping[str, Any], draws, t):
    """Vertices (…, n, m + 1, 2), half widths and luminances (…, n, 1) of every spline.

    One formula for both paths: `p` holds numbers and `draws`, `t` numpy arrays for the numpy
    render, or (b, 1, 1) tensors and tensors for the exact torch one (a leading batch axis).
    """
    xp = array_module(draws)
    centre_x = 0.5 + p["position_random"] * (draws[_CX] - 0.5)
    centre_y = 0.5 + p["position_random"] * (draws[_CY] - 0.5)
    angle = 2 * np.pi * p["rotation"] + np.pi * p["rotation_random"] * (draws[_ANGLE] - 0.5)
    length = p["scale"] * (1.0 - p["scale_random"] * draws[_LENGTH])
    wobble = MAX_WOBBLE * p["distortion"] * (1.0 - p["distortion_random"] * draws[_DISTORT]) * length
    waves = 0.5 + 4.0 * p["distortion_frequency"]

    phase1, phase2 = 2 * np.pi * draws[_PHASE1], 2 * np.pi * draws[_PHASE2]
    lateral = wobble * (0.7 * xp.sin(2 * np.pi * waves * t + phase1)
                        + 0.3 * xp.sin(2 * np.pi * 2.3 * waves * t + phase2))
    along = (t - 0.5) * length
    dx, dy = xp.cos(angle), xp.sin(angle)
    x = centre_x + along * dx - lateral * dy
    y = centre_y + along * dy + lateral * dx
    half_width = 0.5 * WIDTH_UNIT * p["width"] * (1.0 - p["width_random"] * draws[_WIDTH])
    luminance = 1.0 - p["luminance_random"] * draws[_LUM]
    return xp.stack([x, y], axis=-1), half_width, luminance


def spline_segments(p: Params, seed: int) -> Segments:
    """Build the polylines of all splines of one image, vectorised over splines and segments."""
    n, m = p["spline_number"], p["max_segments"]
    t = np.linspace(0.0, 1.0, m + 1)[None, :]
    points, half_width, luminance = spline_polylines(p, spline_draws(n, seed), t)
    return Segments(
        a=points[:, :-1].reshape(-1, 2),
        b=points[:, 1:].reshape(-1, 2),
        ta=np.tile(t[0, :-1], n),
        tb=np.tile(t[0, 1:], n),
        half_width=np.repeat(half_width[:, 0], m),
        luminance=np.repeat(luminance[:, 0], m),
    )


def segment_boxes(a: np.ndarray, b: np.ndarray, half_width: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each segment's pixel box (low corner and extent; pixel units in, integers out) and its
    bucket key: segments of similar box size (powers of two per axis) share one padded box.
    Padding pixels lie outside the margin, so they get 0 and need no mask."""
    margin = np.maximum(half_width, 1.0)[:, None]
    low = np.ceil(np.minimum(a, b) - margin - 0.5).astype(np.int64)
    extent = np.floor(np.maximum(a, b) + margin - 0.5).astype(np.int64) - low + 1
    bucket = np.ceil(np.log2(np.maximum(extent, 1))).astype(np.int64)
    return low, extent, bucket[:, 0] * 64 + bucket[:, 1]


def box_chunks(extent: np.ndarray, keys: np.ndarray, keep: np.ndarray, elements: int = _CHUNK_ELEMENTS):
    """Yield (segment indices, kx, ky): the kept segments by bucket, in chunks of about
    `elements` box pixels."""
    for key in np.unique(keys[keep]):
        sel = np.flatnonzero(keep & (keys == key))
        kx, ky = (int(k) for k in extent[sel].max(axis=0))
        step = max(1, elements // (kx * ky))
        for i in np.array_split(sel, range(step, len(sel), step)):
            yield i, kx, ky


def segment_profile(px, py, seg_x, seg_y, ta, tb, half_width, luminance):
    """Segment values at pixels offset (px, py) from the segment start (pixel units; all broadcast).

    The profile is (1 − s²)² across the line, s = distance / half width, where the half width
    tapers as sin(πt) towards the spline's ends and is at least one pixel; below that the amplitude
    shrinks by half width / one pixel, keeping the line's ink resolution independent. Numpy arrays
    or torch tensors (then differentiable in the end points, widths and luminances).
    """
    xp = array_module(px)
    seg_len2 = lower_bound(seg_x * seg_x + seg_y * seg_y, 1e-12)
    h = ((px * seg_x + py * seg_y) / seg_len2).clip(0.0, 1.0)
    ex = px - h * seg_x
    ey = py - h * seg_y
    t = ta + h * (tb - ta)
    width = half_width * xp.sin(np.pi * t)
    drawn = lower_bound(width, 1.0)
    s2 = (ex * ex + ey * ey) / (drawn * drawn)
    fall = lower_bound(1.0 - s2, 0.0)
    return luminance * (width / drawn) * (fall * fall)


def rasterize(seg: Segments, res: int) -> np.ndarray:
    """Draw the segments on the torus and max-combine them: a (res, res) float64 image."""
    out = np.zeros(res * res, np.float64)
    a, b, half_width = seg.a * res, seg.b * res, seg.half_width * res  # pixel units from here on
    low, extent, keys = segment_boxes(a, b, half_width)
    keep = (half_width > 0) & (seg.luminance > 0)
    for i, kx, ky in box_chunks(extent, keys, keep):
        col = low[i, 0, None, None] + np.arange(kx)[None, None, :]  # (S, 1, kx)
        row = low[i, 1, None, None] + np.arange(ky)[None, :, None]  # (S, ky, 1)
        seg_xy = b[i] - a[i]
        value = segment_profile(col + 0.5 - a[i, 0, None, None], row + 0.5 - a[i, 1, None, None],
                                seg_xy[:, 0, None, None], seg_xy[:, 1, None, None],
                                *(v[i, None, None] for v in (seg.ta, seg.tb, half_width, seg.luminance)))
        flat = (row % res) * res + (col % res)
        hit = value > 0
        np.maximum.at(out, flat[hit], value[hit])
    return out.reshape(res, res)


def rasterize_torch(seg: Segments, item: np.ndarray, batch: int, res: int) -> torch.Tensor:
    """`rasterize` for segments held as tensors, differentiable: a (batch, res, res) image where
    segment j lands in image `item[j]`.

    The same padded boxes by bucket as `rasterize`, for the segments of all images together.
    Boxes come from the detached end points (a box only has to contain the profile's support,
    where value and slope vanish at its edge). Every segment is drawn, zero-width ones too, so
    the image stays connected to every parameter; a scatter-max combines them.
    """
    a, b, half_width = seg.a * res, seg.b * res, seg.half_width * res
    device = a.device
    low, extent, keys = segment_boxes(*(v.detach().cpu().double().numpy() for v in (a, b, half_width)))
    # Per segment, gathered once per chunk: start point, direction, ta, tb, half width, luminance;
    # box corner and the offset of the segment's image in the flat output.
    floats = torch.cat([a, b - a, torch.stack([seg.ta, seg.tb, half_width, seg.luminance], dim=1)], dim=1)
    ints = torch.from_numpy(np.concatenate([low, (item * (res * res))[:, None]], axis=1)).to(device)
    out = torch.zeros(batch * res * res, dtype=a.dtype, device=device)
    # With gradients, one out-of-place scatter at the end (a copy of the image per chunk would
    # cost more than the chunk); without, each chunk is scattered in place as it is drawn.
    pending: list[tuple[torch.Tensor, torch.Tensor]] = []
    for i, kx, ky in box_chunks(extent, keys, np.ones(len(keys), bool), TORCH_CHUNK_ELEMENTS):
        pick = torch.from_numpy(i).to(device)
        f = floats.index_select(0, pick)[:, :, None, None]
        k = ints.index_select(0, pick)[:, :, None, None]
        col = k[:, 0] + torch.arange(kx, device=device)[None, None, :]  # (S, 1, kx)
        row = k[:, 1] + torch.arange(ky, device=device)[None, :, None]  # (S, ky, 1)
        value = segment_profile(col + 0.5 - f[:, 0], row + 0.5 - f[:, 1], *f[:, 2:].unbind(1)).reshape(-1)
        flat = (k[:, 2] + (row % res) * res + col % res).reshape(-1)
        if value.requires_grad:
            pending.append((flat, value))
        else:
            out.scatter_reduce_(0, flat, value, "amax")
    if pending:
        flats, values = zip(*pending)
        out = out.scatter_reduce(0, torch.cat(flats), torch.cat(values), "amax")
    return out.reshape(batch, res, res)


class Scratches(Generator):
    name = "scratches"
    stochastic = True
    description = "random wobbly tapered polyline scratches, max-combined (Substance Scratches Generator)"
    space = _space()

    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        k = -(-MIN_RASTER_RES // res)
        img = rasterize(spline_segments(params, seed), res * k)
        return img.reshape(res, k, res, k).mean(axis=(1, 3))

    def _render_torch(self, discrete: dict[str, int], continuous: dict[str, torch.Tensor], res: int,
                      seed: int) -> torch.Tensor:
        batch = next(iter(continuous.values())).shape[0]
        whole = ParamGroup(torch.arange(batch), discrete, continuous)
        return self._render_torch_groups([whole], res, seed)

    def _render_torch_groups(self, parts: list[ParamGroup], res: int, seed: int) -> torch.Tensor:
        """Every group's segments, then one rasterisation for the whole batch: the counts only
        change how many segments there are."""
        pieces, items = [], []
        for part in parts:
            pieces.append(self._segments_torch(part.discrete, part.continuous, seed))
            per_item = part.discrete["spline_number"] * part.discrete["max_segments"]
            items.append(np.repeat(part.index.cpu().numpy(), per_item))
        segments = Segments(*(torch.cat([getattr(s, f.name) for s in pieces]) for f in fields(Segments)))
        batch = sum(len(part.index) for part in parts)
        k = -(-MIN_RASTER_RES // res)
        img = rasterize_torch(segments, np.concatenate(items), batch, res * k)
        return img.reshape(batch, res, k, res, k).mean(dim=(2, 4))

    @staticmethod
    def _segments_torch(discrete: dict[str, int], continuous: dict[str, torch.Tensor], seed: int) -> Segments:
        """`spline_segments` for b items sharing the counts: tensors of b·n·m segments, item-major."""
        n, m = discrete["spline_number"], discrete["max_segments"]
        batch = next(iter(continuous.values())).shape[0]
        device = next(iter(continuous.values())).device
        p = {name: value[:, None, None] for name, value in continuous.items()}
        t = torch.linspace(0.0, 1.0, m + 1, device=device)[None, :]
        draws = torch.from_numpy(spline_draws(n, seed)).to(device=device, dtype=torch.float32)
        points, half_width, luminance = spline_polylines(p, draws, t)  # (b, n, m + 1, 2), (b, n, 1)
        return Segments(
            a=points[:, :, :-1].reshape(-1, 2),
            b=points[:, :, 1:].reshape(-1, 2),
            ta=t[0, :-1].repeat(batch * n),
            tb=t[0, 1:].repeat(batch * n),
            half_width=half_width.expand(batch, n, m).reshape(-1),
            luminance=luminance.expand(batch, n, m).reshape(-1),
        )


register(Scratches())
