"""Scratches: N random wobbly polyline splines drawn as tapered lines and combined with max.

A model of the Substance Scratches Generator (reference/generators.md §4.1). Spline `i` draws all
its random numbers from `hash_uniform(seed, i, salt)`, so adding splines never moves the ones that
are already there. Lengths and widths are image fractions and each spline is a smooth tapered
profile whose width never drops below one pixel (its amplitude is scaled down instead, so the ink
per unit length is the same at every resolution): this is the analytic anti-aliasing that makes a
512² render box-downsample onto the 128² one. Images under 256² are drawn at 256² or more and
box-filtered down (see `MIN_RASTER_RES`).

Rasterisation gathers per segment instead of per pixel: every segment only evaluates the pixels of
its own bounding box (in unwrapped coordinates, wrapped onto the torus when scattered), and a
scatter-max combines them. The cost is the covered area, not pixels × segments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator
from .hashing import hash_uniform

# Salts of the per-spline random numbers; each quantity owns one stream.
_CX, _CY, _ANGLE, _LENGTH, _WIDTH, _LUM, _DISTORT, _PHASE1, _PHASE2 = range(9)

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
    `half_width`: the spline's half width at its middle; `luminance`: its peak value.
    """

    a: np.ndarray
    b: np.ndarray
    ta: np.ndarray
    tb: np.ndarray
    half_width: np.ndarray
    luminance: np.ndarray


def spline_segments(p: Params, seed: int) -> Segments:
    """Build the polylines of all splines of one image, vectorised over splines and segments."""
    n, m = p["spline_number"], p["max_segments"]
    i = np.arange(n)

    def u(salt: int) -> np.ndarray:
        return hash_uniform(seed, i, salt)[:, None]

    centre_x = 0.5 + p["position_random"] * (u(_CX) - 0.5)
    centre_y = 0.5 + p["position_random"] * (u(_CY) - 0.5)
    angle = 2 * np.pi * p["rotation"] + np.pi * p["rotation_random"] * (u(_ANGLE) - 0.5)
    length = p["scale"] * (1.0 - p["scale_random"] * u(_LENGTH))
    wobble = MAX_WOBBLE * p["distortion"] * (1.0 - p["distortion_random"] * u(_DISTORT)) * length
    waves = 0.5 + 4.0 * p["distortion_frequency"]

    t = np.linspace(0.0, 1.0, m + 1)[None, :]
    phase1, phase2 = 2 * np.pi * u(_PHASE1), 2 * np.pi * u(_PHASE2)
    lateral = wobble * (0.7 * np.sin(2 * np.pi * waves * t + phase1)
                        + 0.3 * np.sin(2 * np.pi * 2.3 * waves * t + phase2))
    along = (t - 0.5) * length
    dx, dy = np.cos(angle), np.sin(angle)
    x = centre_x + along * dx - lateral * dy
    y = centre_y + along * dy + lateral * dx
    points = np.stack([x, y], axis=-1)  # (n, m + 1, 2)

    half_width = 0.5 * WIDTH_UNIT * p["width"] * (1.0 - p["width_random"] * u(_WIDTH))
    luminance = 1.0 - p["luminance_random"] * u(_LUM)
    return Segments(
        a=points[:, :-1].reshape(-1, 2),
        b=points[:, 1:].reshape(-1, 2),
        ta=np.tile(t[0, :-1], n),
        tb=np.tile(t[0, 1:], n),
        half_width=np.repeat(half_width[:, 0], m),
        luminance=np.repeat(luminance[:, 0], m),
    )


def rasterize(seg: Segments, res: int) -> np.ndarray:
    """Draw the segments on the torus and max-combine them: a (res, res) float64 image.

    A segment's profile is (1 − s²)² across the line, s = distance / half width, where the half width
    tapers as sin(πt) towards the spline's ends and is at least one pixel; below that the amplitude
    shrinks by half width / one pixel, keeping the line's ink resolution independent.
    """
    out = np.zeros(res * res, np.float64)
    a, b, half_width = seg.a * res, seg.b * res, seg.half_width * res  # pixel units from here on
    keep = (half_width > 0) & (seg.luminance > 0)
    margin = np.maximum(half_width, 1.0)[:, None]
    low = np.ceil(np.minimum(a, b) - margin - 0.5).astype(np.int64)
    extent = np.floor(np.maximum(a, b) + margin - 0.5).astype(np.int64) - low + 1
    # Segments of similar box size (powers of two per axis) share one padded box; padding pixels lie
    # outside the margin, so they get 0 and need no mask.
    bucket = np.ceil(np.log2(np.maximum(extent, 1))).astype(np.int64)
    keys = bucket[:, 0] * 64 + bucket[:, 1]
    for key in np.unique(keys[keep]):
        sel = np.flatnonzero(keep & (keys == key))
        kx, ky = (int(k) for k in extent[sel].max(axis=0))
        step = max(1, _CHUNK_ELEMENTS // (kx * ky))
        for i in np.array_split(sel, range(step, len(sel), step)):
            _draw_boxes(out, res, low[i], kx, ky, a[i], b[i], seg.ta[i], seg.tb[i], half_width[i],
                        seg.luminance[i])
    return out.reshape(res, res)


def _draw_boxes(out: np.ndarray, res: int, low: np.ndarray, kx: int, ky: int,
                a: np.ndarray, b: np.ndarray, ta: np.ndarray, tb: np.ndarray,
                half_width: np.ndarray, luminance: np.ndarray) -> None:
    """Evaluate a (kx, ky) pixel box per segment and scatter-max it into the flat image `out`."""
    col = low[:, 0, None, None] + np.arange(kx)[None, None, :]  # (S, 1, kx)
    row = low[:, 1, None, None] + np.arange(ky)[None, :, None]  # (S, ky, 1)
    seg = b - a
    seg_len2 = np.maximum((seg * seg).sum(axis=1), 1e-12)
    px = col + 0.5 - a[:, 0, None, None]
    py = row + 0.5 - a[:, 1, None, None]
    h = np.clip((px * seg[:, 0, None, None] + py * seg[:, 1, None, None]) / seg_len2[:, None, None], 0.0, 1.0)
    ex = px - h * seg[:, 0, None, None]
    ey = py - h * seg[:, 1, None, None]
    t = ta[:, None, None] + h * (tb - ta)[:, None, None]
    width = half_width[:, None, None] * np.sin(np.pi * t)
    drawn = np.maximum(width, 1.0)
    s2 = (ex * ex + ey * ey) / (drawn * drawn)
    value = luminance[:, None, None] * (width / drawn) * np.square(np.maximum(0.0, 1.0 - s2))
    flat = (row % res) * res + (col % res)
    hit = value > 0
    np.maximum.at(out, flat[hit], value[hit])


class Scratches(Generator):
    name = "scratches"
    stochastic = True
    description = "random wobbly tapered polyline scratches, max-combined (Substance Scratches Generator)"
    space = _space()

    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        k = -(-MIN_RASTER_RES // res)
        img = rasterize(spline_segments(params, seed), res * k)
        return img.reshape(res, k, res, k).mean(axis=(1, 3))


register(Scratches())
