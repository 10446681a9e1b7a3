"""Brick Generator (Substance): rows of bricks with mortar, bevel, row offsets and per-brick randomness.

The wall lives on the torus. Rows are bands of y, with heights that alternate in pairs when
`middle_size_y` is not 0.5. Each row is shifted by `offset` bricks per row (0.5 = running bond)
plus a random shift keyed by the row index. Columns are then cut from the shifted x. A brick is a
rounded box inset by half the mortar. Its bevel is a ramp of its inner distance to that box, so it
can be box-filtered over the pixel footprint in closed form. That keeps edges anti-aliased at any
resolution, bevel 0 included. Per-brick luminance and slope come from `hash_uniform` of the brick's
(column, row) index, so changing a count keeps the random values of the bricks that remain.
"""

from __future__ import annotations

import numpy as np

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator
from .hashing import hash_uniform
from .shapes import ramp_integral

SALT_LUMINANCE = 1
SALT_SLOPE = 2
SALT_ROW = 3

SPACE = ParamSpace((
    ParamSpec("bricks_x", "int", 1, 64, 4, mean=4, std=2.5, artist_low=2, artist_high=16,
              doc="bricks per row (columns)"),
    ParamSpec("bricks_y", "int", 1, 64, 8, mean=12, std=6, artist_low=4, artist_high=32,
              doc="rows of bricks"),
    ParamSpec("offset", "float", 0.0, 1.0, 0.5, mean=0.5, std=0.15, artist_low=0.0, artist_high=1.0,
              doc="shift of each row relative to the previous one, in bricks (0.5 = running bond)"),
    ParamSpec("offset_random", "float", 0.0, 1.0, 0.0, artist_low=0.0, artist_high=0.0,
              doc="random extra shift per row, in bricks"),
    ParamSpec("gap", "float", 0.0, 1.0, 0.05, mean=0.06, std=0.05, artist_low=0.0, artist_high=0.2,
              doc="mortar joint width as a fraction of the shorter brick side"),
    ParamSpec("bevel", "float", 0.0, 1.0, 0.2, mean=0.15, std=0.12, artist_low=0.0, artist_high=0.5,
              doc="bevel width; 1 ramps all the way to the middle of the shorter side"),
    ParamSpec("bevel_smoothness", "float", 0.0, 1.0, 0.0, artist_low=0.0, artist_high=0.0,
              doc="bevel profile, linear (0) to smoothstep (1)"),
    ParamSpec("corner_rounding", "float", 0.0, 1.0, 0.0, artist_low=0.0, artist_high=0.0,
              doc="corner radius as a fraction of half the shorter brick side"),
    ParamSpec("middle_size_x", "float", 0.0, 1.0, 0.5, mean=0.5, std=0.07, artist_low=0.3, artist_high=0.7,
              doc="width share of alternate columns (0.5 = all equal)"),
    ParamSpec("middle_size_y", "float", 0.0, 1.0, 0.5, mean=0.5, std=0.07, artist_low=0.3, artist_high=0.7,
              doc="height share of alternate rows (0.5 = all equal)"),
    ParamSpec("height_min", "float", 0.0, 1.0, 0.0, artist_low=0.0, artist_high=0.0,
              doc="lowest random brick luminance"),
    ParamSpec("height_max", "float", 0.0, 1.0, 1.0, artist_low=1.0, artist_high=1.0,
              doc="highest brick luminance (every brick's with no variation)"),
    ParamSpec("height_variation", "float", 0.0, 1.0, 0.0, mean=0.3, std=0.3, artist_low=0.0, artist_high=1.0,
              doc="how far per-brick luminance spreads from height_max towards height_min"),
    ParamSpec("slope", "float", 0.0, 1.0, 0.0, mean=0.1, std=0.15, artist_low=0.0, artist_high=0.5,
              doc="depth of a per-brick linear ramp in a random direction"),
))


def alternating_cells(u: np.ndarray, n: int, middle: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split [0, n) into n cells whose widths alternate 2·middle, 2·(1 − middle) in pairs.

    If n is odd, the last cell keeps width 1, so the cells still close up on the torus. Returns
    the cell index, the offset from the cell centre and the cell width for each u, in cell units.
    """
    u = np.where(u >= n, u - n, u)  # float32 `x % n` of a tiny negative x rounds to exactly n
    pair = np.floor(u * 0.5)
    v = u - 2.0 * pair
    second = (v >= 2.0 * middle).astype(u.dtype)
    index = 2.0 * pair + second
    offset = v - (middle + second)
    width = 2.0 * middle + second * (2.0 - 4.0 * middle)
    if n % 2:
        last = pair == n // 2
        index = np.where(last, n - 1, index)
        offset = np.where(last, v - 0.5, offset)
        width = np.where(last, 1.0, width)
    return index.astype(np.intp), offset, width


class BrickGenerator(Generator):
    name = "brick"
    space = SPACE
    description = "brick wall: rows with offsets, mortar, bevel, per-brick luminance and slope"

    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        cols, rows = params["bricks_x"], params["bricks_y"]
        pixel = 1.0 / res
        t = (np.arange(res, dtype=np.float32) + 0.5) * np.float32(pixel)

        # Rows depend on y only; columns depend on x and the brick row only. Both are computed on
        # small arrays and meet in 2-D once. The phases put the image border through the middle of
        # row 0 and a quarter brick from the joints of stack and running bond, so the border looks
        # like any other line of the tiled wall.
        row, off_y, width_y = alternating_cells((t * np.float32(rows) + np.float32(params["middle_size_y"])) % rows,
                                                rows, params["middle_size_y"])
        row_ids = np.arange(rows)
        shift = row_ids * params["offset"] + params["offset_random"] * (hash_uniform(seed, row_ids, SALT_ROW) - 0.5)
        u = t[None, :] * np.float32(cols) + (0.25 - shift % 1.0).astype(np.float32)[:, None]
        col, off_x, width_x = alternating_cells(np.remainder(u, np.float32(cols)), cols, params["middle_size_x"])

        # Geometry in image units; mortar, bevel and rounding scale with the mean brick's shorter side.
        side = min(1.0 / cols, 1.0 / rows)
        mortar = params["gap"] * side
        inner = side - mortar
        bevel = max(params["bevel"] * 0.5 * inner, 1e-3 * pixel)
        half_x = width_x * np.float32(0.5 / cols) - np.float32(0.5 * mortar)  # inner half-extents
        half_y = width_y * np.float32(0.5 / rows) - np.float32(0.5 * mortar)
        half_y_of_row = np.zeros(rows, np.float32)
        half_y_of_row[row] = half_y
        # A corner radius larger than a narrow brick's half-extent would break the box distance.
        radius = np.clip(np.minimum(half_x, half_y_of_row[:, None]), 0.0,
                         np.float32(params["corner_rounding"] * 0.5 * inner))[row]
        dx = (np.abs(off_x) * np.float32(1.0 / cols) - half_x)[row] + radius
        dy = (np.abs(off_y) * np.float32(1.0 / rows) - half_y)[:, None] + radius
        nearer_side = np.maximum(dx, dy)  # radius − distance to the nearer straight side
        outside = np.sqrt(np.maximum(dx, 0.0) ** 2 + np.maximum(dy, 0.0) ** 2)
        depth = radius - outside - np.minimum(nearer_side, 0.0)  # distance inside the rounded inner box

        # Box-filter the bevel ramp over the pixel: ∫ profile between the footprint's two ends in
        # the depth coordinate. The wall is mirror-symmetric about each cell edge, so a footprint
        # end beyond the edge sees the neighbour's equal profile at the mirrored depth.
        smooth = params["bevel_smoothness"]
        scale = np.float32(1.0 / bevel)
        beyond = (radius + np.float32(0.5 * mortar - 0.5 * pixel)) - nearer_side  # to the cell edge − ½ pixel
        inner_end = np.where(beyond >= 0, depth - np.float32(0.5 * pixel), -beyond - np.float32(0.5 * mortar))
        profile = ramp_integral((depth + np.float32(0.5 * pixel)) * scale, smooth)
        profile -= np.copysign(ramp_integral(inner_end * scale, smooth), beyond)
        profile *= np.float32(bevel / pixel)

        base, along_y = self._modulation(params, seed, col, off_x / width_x)
        profile *= base[row] + along_y[row] * (off_y / width_y)[:, None]
        return profile

    @staticmethod
    def _modulation(params: Params, seed: int, col: np.ndarray, ramp_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-brick luminance times a linear ramp, lum·(1 − slope·r) with r ∈ [0, 1] across the brick.

        `col` and `ramp_x` hold, per brick row and pixel column, the brick's column and the offset
        from its centre in brick widths (in [−½, ½]). The result is split as base + along_y·ramp_y,
        with both terms per brick row and pixel column, so only the y ramp needs 2-D work.
        """
        rows, cols = params["bricks_y"], params["bricks_x"]
        c_ids, r_ids = np.meshgrid(np.arange(cols), np.arange(rows), indexing="xy")
        hmax, hmin = params["height_max"], params["height_min"]
        lum = hmax - params["height_variation"] * (hmax - hmin) * hash_uniform(seed, c_ids, r_ids, SALT_LUMINANCE)
        angle = 2.0 * np.pi * hash_uniform(seed, c_ids, r_ids, SALT_SLOPE)
        cos, sin = np.cos(angle), np.sin(angle)
        slope = params["slope"]
        tilt = -lum * slope / (np.abs(cos) + np.abs(sin))  # keeps r within [0, 1] for any direction
        brick = (r_ids[:, :1], col)
        base = (lum * (1.0 - 0.5 * slope))[brick] + (tilt * cos)[brick] * ramp_x
        return base.astype(np.float32), (tilt * sin)[brick].astype(np.float32)


register(BrickGenerator())
