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
import torch

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator
from ..hashing import hash_uniform
from .shapes import array_module, as_float, lower_bound, ramp_integral
from .torch_params import tensors_by_counts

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


def alternating_width(second, middle):
    """The width of a cell, in cell units: 2·middle for the first of a pair, 2·(1 − middle) for
    the second (`second` is 0 or 1)."""
    return 2.0 * middle + second * (2.0 - 4.0 * middle)


def alternating_cells(u, n: int, middle):
    """Split [0, n) into n cells whose widths alternate 2·middle, 2·(1 − middle) in pairs.

    If n is odd, the last cell keeps width 1, so the cells still close up on the torus. Returns
    the cell index (as floats), the offset from the cell centre and the cell width for each u, in
    cell units. `u` and `middle` are numpy arrays and floats, or torch tensors.
    """
    xp = array_module(u, middle)
    u = xp.where(u >= n, u - n, u)  # float32 `x % n` of a tiny negative x rounds to exactly n
    pair = xp.floor(u * 0.5)
    v = u - 2.0 * pair
    second = as_float(v >= 2.0 * middle, u)
    index = 2.0 * pair + second
    offset = v - (middle + second)
    width = alternating_width(second, middle)
    if n % 2:
        last = pair == n // 2
        index = xp.where(last, n - 1, index)
        offset = xp.where(last, v - 0.5, offset)
        width = xp.where(last, 1.0, width)
    return index, offset, width


def rounded_box_profile(dx, dy, radius, mortar, bevel, smoothness, pixel: float):
    """The bevel ramp of a brick, box-filtered over the pixel, from the pixel's signed distances
    (dx, dy) to the straight sides of the brick's inner box, moved in by `radius`.

    The ramp is of the depth inside the rounded inner box; the filter is ∫ profile between the
    footprint's two ends in the depth coordinate. The wall is mirror-symmetric about each cell
    edge, so a footprint end beyond the edge sees the neighbour's equal profile at the mirrored
    depth. Arrays are numpy or torch; scalars are floats (numpy) or broadcastable tensors.
    """
    xp = array_module(dx, dy, radius)
    nearer_side = xp.maximum(dx, dy)  # radius − distance to the nearer straight side
    # + 1e-30: sqrt's derivative stays finite inside the box, and torch's CPU sqrt of exact zeros
    # is ~10× slower than of other values; the depths are unchanged in float32.
    outside = xp.sqrt(lower_bound(dx, 0.0) ** 2 + lower_bound(dy, 0.0) ** 2 + 1e-30)
    depth = radius - outside - nearer_side.clip(None, 0.0)  # distance inside the rounded inner box
    scale = 1.0 / bevel
    beyond = (radius + (0.5 * mortar - 0.5 * pixel)) - nearer_side  # to the cell edge − ½ pixel
    inner_end = xp.where(beyond >= 0, depth - 0.5 * pixel, -beyond - 0.5 * mortar)
    profile = ramp_integral((depth + 0.5 * pixel) * scale, smoothness)
    profile = profile - xp.copysign(ramp_integral(inner_end * scale, smoothness), beyond)
    return profile * (bevel / pixel)


def brick_shading(lum_u, cos, sin, params):
    """Per-brick luminance times a linear ramp, lum·(1 − slope·r) with r ∈ [0, 1] across the brick,
    split as flat + tilt_x·ramp_x + tilt_y·ramp_y (ramps in brick sizes, in [−½, ½]).

    `lum_u` and the slope direction (cos, sin) are per brick, from the hashes; `params` holds
    floats (numpy) or tensors that broadcast against them (torch). Returns (flat, tilt_x, tilt_y).
    """
    hmax, hmin, slope = params["height_max"], params["height_min"], params["slope"]
    lum = hmax - params["height_variation"] * (hmax - hmin) * lum_u
    tilt = -lum * slope / (abs(cos) + abs(sin))  # keeps r within [0, 1] for any direction
    return lum * (1.0 - 0.5 * slope), tilt * cos, tilt * sin


def brick_hashes(seed: int, cols: int, rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The random numbers of the wall, from the brick and row indices only: per brick (rows, cols)
    the luminance uniform and the slope direction's cos and sin, and per row its shift uniform."""
    c_ids, r_ids = np.meshgrid(np.arange(cols), np.arange(rows), indexing="xy")
    angle = 2.0 * np.pi * hash_uniform(seed, c_ids, r_ids, SALT_SLOPE)
    return (hash_uniform(seed, c_ids, r_ids, SALT_LUMINANCE), np.cos(angle), np.sin(angle),
            hash_uniform(seed, np.arange(rows), SALT_ROW))


#: `brick_hashes` on a device, kept per counts: hashing is a sixth of a 256² render.
brick_hashes_torch = tensors_by_counts(brick_hashes)


def constant_zero(value: torch.Tensor) -> bool:
    """Whether a parameter is 0 for the whole batch and needs no gradient: the terms it scales can
    then be left out, which saves full-image passes and changes no value or gradient."""
    return not value.requires_grad and not bool(value.any())


class BrickGenerator(Generator):
    name = "brick"
    space = SPACE
    description = "brick wall: rows with offsets, mortar, bevel, per-brick luminance and slope"

    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        cols, rows = params["bricks_x"], params["bricks_y"]
        pixel = 1.0 / res
        t = (np.arange(res, dtype=np.float32) + 0.5) * np.float32(pixel)
        lum_u, cos, sin, row_u = brick_hashes(seed, cols, rows)

        # Rows depend on y only; columns depend on x and the brick row only. Both are computed on
        # small arrays and meet in 2-D once. The phases put the image border through the middle of
        # row 0 and a quarter brick from the joints of stack and running bond, so the border looks
        # like any other line of the tiled wall.
        row, off_y, width_y = alternating_cells((t * np.float32(rows) + np.float32(params["middle_size_y"])) % rows,
                                                rows, params["middle_size_y"])
        row = row.astype(np.intp)
        shift = np.arange(rows) * params["offset"] + params["offset_random"] * (row_u - 0.5)
        u = t[None, :] * np.float32(cols) + (0.25 - shift % 1.0).astype(np.float32)[:, None]
        col, off_x, width_x = alternating_cells(np.remainder(u, np.float32(cols)), cols, params["middle_size_x"])
        col = col.astype(np.intp)

        # Geometry in image units; mortar, bevel and rounding scale with the mean brick's shorter side.
        side = min(1.0 / cols, 1.0 / rows)
        mortar = params["gap"] * side
        inner = side - mortar
        bevel = max(params["bevel"] * 0.5 * inner, 1e-3 * pixel)
        half_x = width_x * (0.5 / cols) - 0.5 * mortar  # inner half-extents
        half_y = width_y * (0.5 / rows) - 0.5 * mortar
        half_y_of_row = np.zeros(rows, np.float32)
        half_y_of_row[row] = half_y
        # A corner radius larger than a narrow brick's half-extent would break the box distance.
        radius = np.clip(np.minimum(half_x, half_y_of_row[:, None]), 0.0,
                         np.float32(params["corner_rounding"] * 0.5 * inner))[row]
        dx = (np.abs(off_x) * np.float32(1.0 / cols) - half_x)[row] + radius
        dy = (np.abs(off_y) * np.float32(1.0 / rows) - half_y)[:, None] + radius
        profile = rounded_box_profile(dx, dy, radius, mortar, bevel, params["bevel_smoothness"], pixel)

        flat, tilt_x, tilt_y = brick_shading(lum_u, cos, sin, params)
        brick = (np.arange(rows)[:, None], col)
        base = (flat[brick] + tilt_x[brick] * (off_x / width_x)).astype(np.float32)
        along_y = tilt_y[brick].astype(np.float32)
        profile *= base[row] + along_y[row] * (off_y / width_y)[:, None]
        return profile

    def _render_torch(self, discrete: dict[str, int], continuous: dict[str, torch.Tensor], res: int,
                      seed: int) -> torch.Tensor:
        cols, rows = discrete["bricks_x"], discrete["bricks_y"]
        p = {name: value[:, None, None] for name, value in continuous.items()}  # (b, 1, 1)
        device = p["gap"].device
        pixel = 1.0 / res
        t = (torch.arange(res, dtype=torch.float32, device=device) + 0.5) * pixel
        lum_u, cos, sin, row_u = brick_hashes_torch(seed, cols, rows, device)

        # The same small per-row (b, res) and per-(brick row, x) (b, rows, res) arrays as `_render`,
        # gathered to 2-D by each pixel row's brick row.
        row, off_y, width_y = alternating_cells((t * rows + p["middle_size_y"][:, 0]) % rows, rows,
                                                p["middle_size_y"][:, 0])
        batch = torch.arange(row.shape[0], device=device)[:, None]
        pick = (batch * rows + row.long()).flatten()  # each pixel row's brick row in (b·rows)

        def by_row(a: torch.Tensor) -> torch.Tensor:
            """(b, rows, res) per brick row → (b, res, res) per pixel row: whole rows copied."""
            return a.flatten(0, 1).index_select(0, pick).view(-1, res, res)

        row_ids = torch.arange(rows, dtype=torch.float32, device=device)[:, None]
        shift = row_ids * p["offset"] + p["offset_random"] * (row_u[:, None] - 0.5)
        u = t * cols + (0.25 - shift % 1.0)
        col, off_x, width_x = alternating_cells(u % cols, cols, p["middle_size_x"])
        col = col.long()

        side = min(1.0 / cols, 1.0 / rows)
        mortar = p["gap"] * side
        inner = side - mortar
        bevel = lower_bound(p["bevel"] * 0.5 * inner, 1e-3 * pixel)
        half_x = width_x * (0.5 / cols) - 0.5 * mortar
        half_y = width_y * (0.5 / rows) - 0.5 * mortar[:, 0]
        dx = off_x.abs() * (1.0 / cols) - half_x
        dy = (off_y.abs() * (1.0 / rows) - half_y)[:, :, None]  # (b, res, 1) while no radius is added
        if constant_zero(p["corner_rounding"]):
            radius = 0.0
        else:
            row_ids = torch.arange(rows, device=device)
            width_of_row = alternating_width((row_ids % 2).float(), p["middle_size_y"][:, 0])
            if rows % 2:
                width_of_row = torch.where(row_ids == rows - 1, 1.0, width_of_row)
            half_y_of_row = width_of_row * (0.5 / rows) - 0.5 * mortar[:, 0]
            radius = torch.minimum(torch.minimum(half_x, half_y_of_row[:, :, None]).clip(0.0, None),
                                   p["corner_rounding"] * 0.5 * inner)
            dx = dx + radius
            radius = by_row(radius)
            dy = dy + radius
        smoothness = 0.0 if constant_zero(p["bevel_smoothness"]) else p["bevel_smoothness"]
        profile = rounded_box_profile(by_row(dx), dy, radius, mortar, bevel, smoothness, pixel)

        flat, tilt_x, tilt_y = brick_shading(lum_u, cos, sin, p)  # (b, rows, cols)
        base = flat.gather(2, col) + tilt_x.gather(2, col) * (off_x / width_x)
        along_y = tilt_y.gather(2, col)
        return profile * torch.addcmul(by_row(base), by_row(along_y), (off_y / width_y)[:, :, None])


register(BrickGenerator())
