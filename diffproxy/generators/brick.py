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
from .torch_params import ParamGroup, chunk_starts, compose_in_chunks, padded_by_item, tensors_by_counts, ungroup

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


def lone_last(pair, n):
    """Whether the cells of pair `pair` (cell index // 2) are the last cell of an odd count `n`,
    which is alone in its pair and keeps width 1 (ints, or arrays and tensors that broadcast)."""
    return (pair == n // 2) & (n % 2 == 1)


def alternating_cells(u, n, middle):
    """Split [0, n) into n cells whose widths alternate 2·middle, 2·(1 − middle) in pairs.

    If n is odd, the last cell keeps width 1, so the cells still close up on the torus. Returns
    the cell index (as floats), the offset from the cell centre and the cell width for each u, in
    cell units. `u` and `middle` are numpy arrays and floats, or torch tensors; `n` is an int or
    (torch) a float tensor of counts that broadcasts against `u`.
    """
    xp = array_module(u, middle)
    u = xp.where(u >= n, u - n, u)  # float32 `x % n` of a tiny negative x rounds to exactly n
    pair = xp.floor(u * 0.5)
    v = u - 2.0 * pair
    second = as_float(v >= 2.0 * middle, u)
    index = 2.0 * pair + second
    offset = v - (middle + second)
    width = alternating_width(second, middle)
    if isinstance(n, torch.Tensor) or n % 2:
        last = lone_last(pair, n)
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
    beyond = (radius + (0.5 * mortar - 0.5 * pixel)) - nearer_side  # to the cell edge − ½ pixel
    return depth_profile(depth, beyond, mortar, bevel, smoothness, pixel)


def depth_profile(depth, beyond, mortar, bevel, smoothness, pixel: float):
    """The box-filtered bevel ramp at a pixel `depth` inside the rounded inner box, `beyond` its
    distance to the cell edge less half a pixel (negative: the footprint crosses the edge)."""
    xp = array_module(depth, beyond)
    scale = 1.0 / bevel
    inner_end = xp.where(beyond >= 0, depth - 0.5 * pixel, -beyond - 0.5 * mortar)
    profile = ramp_integral((depth + 0.5 * pixel) * scale, smoothness)
    profile = profile - xp.copysign(ramp_integral(inner_end * scale, smoothness), beyond)
    return profile * (bevel / pixel)


def side_profile(d, mortar, bevel, smoothness, pixel: float):
    """`rounded_box_profile` of a pixel whose nearer straight side is at signed distance `d`
    (max(dx, dy) of the unshifted box), wherever it is not beyond both sides of a corner.

    There the depth inside the rounded box is −d whatever the radius, so the profile depends on
    d alone and falls as d grows: the profile of max(dx, dy) is the minimum of the two sides'
    profiles, which the torch version computes per brick row and per pixel row, not per pixel.
    """
    return depth_profile(-d, (0.5 * mortar - 0.5 * pixel) - d, mortar, bevel, smoothness, pixel)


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

    def _render_torch_groups(self, parts: list[ParamGroup], res: int, seed: int) -> torch.Tensor:
        """Every group in one vectorised render: the counts are per-item tensors, and the tables
        per brick row and per brick are padded to the batch's most rows and columns."""
        batch = ungroup(parts)
        p = {name: value[:, None, None] for name, value in batch.continuous.items()}  # (b, 1, 1)
        cols, rows = batch.discrete["bricks_x"][:, None, None], batch.discrete["bricks_y"][:, None, None]
        device, dtype = p["gap"].device, p["gap"].dtype
        pixel = 1.0 / res
        t = (torch.arange(res, dtype=dtype, device=device) + 0.5) * pixel
        lum_u, cos, sin, row_u = padded_hashes(parts, batch.group, seed, device)
        most_rows = row_u.shape[1]

        # The same small per-row (b, res) and per-(brick row, x) (b, rows, res) arrays as `_render`;
        # `compose` gathers them to 2-D by each pixel row's brick row.
        row, off_y, width_y = alternating_cells((t * rows[:, 0] + p["middle_size_y"][:, 0]) % rows[:, 0], rows[:, 0],
                                                p["middle_size_y"][:, 0])
        items = torch.arange(row.shape[0], device=device)[:, None]
        pick = (items * most_rows + row.long()).flatten()  # each pixel row's brick row in (b·rows)

        row_ids = torch.arange(most_rows, dtype=dtype, device=device)[:, None]
        shift = row_ids * p["offset"] + p["offset_random"] * (row_u[:, :, None] - 0.5)
        u = t * cols + (0.25 - shift % 1.0)
        col, off_x, width_x = alternating_cells(u % cols, cols, p["middle_size_x"])
        col = col.long()

        side = torch.minimum(1.0 / cols, 1.0 / rows)
        mortar = p["gap"] * side
        inner = side - mortar
        bevel = lower_bound(p["bevel"] * 0.5 * inner, 1e-3 * pixel)
        half_x = width_x * (0.5 / cols) - 0.5 * mortar
        half_y = width_y * (0.5 / rows[:, 0]) - 0.5 * mortar[:, 0]
        dx = off_x.abs() * (1.0 / cols) - half_x  # (b, rows, res)
        dy = (off_y.abs() * (1.0 / rows[:, 0]) - half_y)[:, :, None]  # (b, res, 1)
        smoothness = 0.0 if constant_zero(p["bevel_smoothness"]) else p["bevel_smoothness"]
        # A pixel's profile is the lower of its two sides' (`side_profile`): two small tables and
        # one minimum per pixel, where the numpy version evaluates the whole formula per pixel.
        across = side_profile(dx, mortar, bevel, smoothness, pixel).flatten(0, 1)  # (b·rows, res)
        along = side_profile(dy, mortar, bevel, smoothness, pixel).flatten(0, 1)  # (b·res, 1)
        corners = corner_rows(dx, dy, pick, p, rows, mortar, bevel, inner, half_x, smoothness, res)
        flat, tilt_x, tilt_y = brick_shading(lum_u, cos, sin, p)  # (b, rows, cols)
        base = (flat.gather(2, col) + tilt_x.gather(2, col) * (off_x / width_x)).flatten(0, 1)
        tilt = tilt_y.gather(2, col).flatten(0, 1)
        ramp = (off_y / width_y).flatten()[:, None]  # (b·res, 1)
        return compose(pick, across, along, corners, base, tilt, ramp, res)


def compose(pick: torch.Tensor, across: torch.Tensor, along: torch.Tensor,
            corners: tuple[torch.Tensor, torch.Tensor] | None, base: torch.Tensor, tilt: torch.Tensor,
            ramp: torch.Tensor, res: int) -> torch.Tensor:
    """The images from the wall's tables: each pixel row `pick`s its brick row of `across` (the
    profile across x), `base` and `tilt` (the shading) and has its own `along` (the profile
    along y) and `ramp`: min(across, along) · (base + tilt · ramp), then the `corners` rows
    (indices, values) replace theirs; in chunks of whole images (`compose_in_chunks`)."""
    grad = any(t.requires_grad for t in (across, along, base, tilt, ramp) + (corners or ()))
    if corners is not None:   # each chunk's slice of the corner rows, found in one search (one host sync)
        index, values = corners
        bounds = torch.searchsorted(index, torch.tensor(chunk_starts(len(pick), res), device=index.device)).tolist()

    def chunk(k: int, within: slice, out: torch.Tensor | None) -> torch.Tensor:
        rows = pick[within]
        if out is None:
            profile = torch.minimum(across.index_select(0, rows), along[within])
        else:
            profile = torch.index_select(across, 0, rows, out=out)
            torch.minimum(profile, along[within], out=profile)
        if corners is not None:
            first, last = bounds[k], bounds[k + 1]
            if last > first or grad:
                where = index[first:last] - within.start
                profile = (profile.index_copy(0, where, values[first:last]) if grad
                           else profile.index_copy_(0, where, values[first:last]))
        shade = base.index_select(0, rows)
        if grad:
            return profile * torch.addcmul(shade, tilt.index_select(0, rows), ramp[within])
        return profile.mul_(shade.addcmul_(tilt.index_select(0, rows), ramp[within]))

    return compose_in_chunks(len(pick), res, across, grad, chunk)


def padded_hashes(parts: list[ParamGroup], group: torch.Tensor, seed: int, device: torch.device
                  ) -> tuple[torch.Tensor, ...]:
    """Each item's `brick_hashes`, padded to the batch's most rows and columns: (b, rows, cols) ×3
    and (b, rows). The padding is never gathered; its slope direction is (1, 0), so the shading's
    division by |cos| + |sin| stays finite (no NaN gradient)."""
    per_group = [brick_hashes_torch(seed, g.discrete["bricks_x"], g.discrete["bricks_y"], device) for g in parts]
    return tuple(padded_by_item(per_group, group, fills=(0.0, 1.0, 0.0, 0.0)))


def corner_rows(dx: torch.Tensor, dy: torch.Tensor, pick: torch.Tensor, p: dict[str, torch.Tensor],
                rows: torch.Tensor, mortar: torch.Tensor, bevel: torch.Tensor, inner: torch.Tensor,
                half_x: torch.Tensor, smoothness: float | torch.Tensor,
                res: int) -> tuple[torch.Tensor, torch.Tensor] | None:
    """The pixel rows that pass beside a corner of the rounded inner box (less than its radius
    inside the straight side, or less than half a pixel outside it), as their indices in
    (b·res) and their profiles by the whole `rounded_box_profile`, or None: elsewhere the
    minimum of the sides' profiles is exact. Without corner rounding these are at most one pixel
    row per brick edge."""
    pixel = 1.0 / res
    if constant_zero(p["corner_rounding"]):
        radius, reach = 0.0, 0.0
    else:
        row_ids = torch.arange(dx.shape[1], device=dx.device)
        width_of_row = torch.where(lone_last(row_ids // 2, rows[:, 0]), 1.0,
                                   alternating_width((row_ids % 2).float(), p["middle_size_y"][:, 0]))
        half_y_of_row = width_of_row * (0.5 / rows[:, 0]) - 0.5 * mortar[:, 0]
        reach = p["corner_rounding"] * 0.5 * inner
        radius = torch.minimum(torch.minimum(half_x, half_y_of_row[:, :, None]).clip(0.0, None), reach)
        reach = reach[:, 0]
    with torch.no_grad():
        beside = ((dy[:, :, 0] > -reach) & (dy[:, :, 0] < 0.5005 * pixel)).flatten()
    index = (torch.from_numpy(np.flatnonzero(beside.numpy())) if beside.device.type == "cpu"
             else beside.nonzero().squeeze(1))
    if not len(index) and not (isinstance(radius, torch.Tensor) and radius.requires_grad):
        return None  # (with no rows, a radius that needs a gradient still gets its 0 through them)
    brick_row, item = pick.index_select(0, index), index // res

    def per_row(value: torch.Tensor | float) -> torch.Tensor | float:
        """A (b, 1, 1) parameter as one value per selected pixel row, (n, 1)."""
        return value.flatten().index_select(0, item)[:, None] if isinstance(value, torch.Tensor) else value

    if isinstance(radius, torch.Tensor):
        radius = radius.flatten(0, 1).index_select(0, brick_row)
    dx_rows = dx.flatten(0, 1).index_select(0, brick_row) + radius
    dy_rows = dy.flatten(0, 1).index_select(0, index) + radius
    return index, rounded_box_profile(dx_rows, dy_rows, radius, per_row(mortar), per_row(bevel), per_row(smoothness),
                                      pixel)


register(BrickGenerator())
