"""Tile Generator (Substance), Paraboloid and Brick patterns: a grid of randomised instances.

One engine serves both patterns. Every tile of the nx × ny grid is an instance with a jittered
centre, a half-size, a rotation and a luminance; its random numbers come from a hash of the
*wrapped* tile index (one salt per attribute), so changing a count leaves the other tiles' values
alone. Rendering gathers instead of splatting: each pixel visits the few tiles whose reach can
cover it, maps itself into each tile's local frame g ∈ [−1, 1]², evaluates the pattern shape there
and keeps the maximum (blending max over a background of 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np
import torch

from ..params import ParamSpace, ParamSpec, Params
from . import register, shapes
from .base import Generator
from ..hashing import hash_uniform, random_factor
from .shapes import array_module, lower_bound
from .torch_params import ParamGroup, compose_in_chunks, padded_by_item, tensors_by_counts, ungroup

#: Salts of the per-tile random attributes (one independent uniform per attribute and tile).
SALT_JITTER_X, SALT_JITTER_Y, SALT_SCALE, SALT_ROTATION, SALT_LUMINANCE, SALT_MASK = range(1, 7)

#: Width in u of the step that drops a tile whose mask uniform u is below random_mask: the step is
#: 1 from u = random_mask up, so it is the hard threshold but for the tiles within this width of it,
#: and random_mask's gradient is the step's (0 unless a tile sits on the threshold).
MASK_STEP = 1e-6

#: How far (in cells) the torch version widens its float32 tile reach, so rounding never drops a tile.
REACH_MARGIN = 1e-3

#: Narrowest bevel of the Brick pattern, in pixels: its edges stay anti-aliased (`_brick_frame`).
AA_BEVEL_PX = 1.5


def _common_specs() -> tuple[ParamSpec, ...]:
    """The parameters both patterns share (those of Substance's Tile Generator), in proxy order."""
    return (
        ParamSpec("x_amount", "int", 1, 64, 10, mean=7, std=4, artist_low=2, artist_high=16,
                  doc="tiles along x"),
        ParamSpec("y_amount", "int", 1, 64, 10, mean=7, std=4, artist_low=2, artist_high=16,
                  doc="tiles along y"),
        ParamSpec("scale", "float", 0.0, 2.0, 1.0, mean=1.0, std=0.12, artist_low=0.5, artist_high=1.5,
                  doc="instance size as a fraction of its cell"),
        ParamSpec("scale_random", "float", 0.0, 1.0, 0.0, mean=0.0, std=0.15,
                  doc="per-tile size shrink: size × lerp(1, u, scale_random)"),
        ParamSpec("position_random", "float", 0.0, 1.0, 0.0, mean=0.0, std=0.12,
                  doc="per-tile jitter of the centre, in cells (±)"),
        ParamSpec("position_offset", "float", 0.0, 1.0, 0.0, mean=0.3, std=0.35,
                  doc="x offset of row j: j · position_offset cells (0.5 = running bond)"),
        ParamSpec("rotation_random", "float", 0.0, 1.0, 0.0, mean=0.0, std=0.02,
                  doc="per-tile rotation, ± this many turns"),
        ParamSpec("luminance_random", "float", 0.0, 1.0, 0.0, mean=0.35, std=0.3,
                  doc="per-tile luminance lerp(1, u, luminance_random)"),
        ParamSpec("random_mask", "float", 0.0, 1.0, 0.0, mean=0.0, std=0.12, artist_low=0.0, artist_high=0.5,
                  doc="drop each tile whose random number is below this"),
    )


def _brick_specs() -> tuple[ParamSpec, ...]:
    """The Brick pattern's extra parameters: bevel width and the interstice (gap) per axis."""
    return (
        ParamSpec("pattern_specific", "float", 0.0, 1.0, 0.2, mean=0.2, std=0.15,
                  doc="bevel width, as a fraction of the tile half-size"),
        ParamSpec("interstice_x", "float", 0.0, 1.0, 0.0, mean=0.03, std=0.08, artist_low=0.0, artist_high=0.5,
                  doc="gap between tiles along x, as a fraction of the cell"),
        ParamSpec("interstice_y", "float", 0.0, 1.0, 0.0, mean=0.03, std=0.08, artist_low=0.0, artist_high=0.5,
                  doc="gap between tiles along y, as a fraction of the cell"),
    )


@dataclass(frozen=True)
class TileLayout:
    """Per-tile attributes on the (ny, nx) grid; tile (i, j) is centred at cell coordinates
    (i + row_offset[j] + jitter_x, j + jitter_y), so tile (0, 0) sits on the image corner and the
    image border runs through tiles, not along their edges (which would look like a seam).

    numpy arrays for `render`; for `render_torch`, tensors with a leading batch axis and
    row_offset of shape (b, ny, 1).
    """

    row_offset: np.ndarray  # (ny,) cells
    jitter_x: np.ndarray  # (ny, nx) cells
    jitter_y: np.ndarray  # (ny, nx) cells
    half_x: np.ndarray  # (ny, nx) image units
    half_y: np.ndarray  # (ny, nx) image units
    angle: np.ndarray  # (ny, nx) radians
    luminance: np.ndarray  # (ny, nx), 0 for masked tiles

    @property
    def shape(self) -> tuple[int, int]:
        return self.luminance.shape[-2:]


def tile_uniforms(seed: int, nx: int, ny: int) -> dict[int, np.ndarray]:
    """One uniform per tile and salt, (ny, nx), from hashes of the tile index: they depend only on
    the counts and the seed, so the torch version takes the same numbers."""
    j, i = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    return {salt: hash_uniform(seed, i, j, salt)
            for salt in (SALT_JITTER_X, SALT_JITTER_Y, SALT_SCALE, SALT_ROTATION, SALT_LUMINANCE, SALT_MASK)}


#: `tile_uniforms` on a device, kept per counts: hashing costs about a quarter of a 256² render.
tile_uniforms_torch = tensors_by_counts(tile_uniforms)


def tile_layout(p: Params, seed: int) -> TileLayout:
    """Draw every tile's attributes from hashes of its (wrapped) index."""
    nx, ny = int(p["x_amount"]), int(p["y_amount"])
    return place_tiles(p, tile_uniforms(seed, nx, ny), np.arange(ny))


def place_tiles(p: Mapping[str, Any], u: dict[int, Any], row_ids, counts: tuple[Any, Any] | None = None) -> TileLayout:
    """The tile attributes from the per-tile uniforms `u` (by salt) and the row indices: numpy
    arrays and floats, or tensors that broadcast (the torch version's (b, 1, 1) parameters).
    `counts` (nx, ny) default to the grid's shape; the torch version's grids are padded, so it
    gives them as (b, 1, 1) tensors."""
    nx, ny = counts if counts is not None else u[SALT_MASK].shape[-2:][::-1]
    size = p["scale"] * random_factor(u[SALT_SCALE], p["scale_random"])
    keep = ((u[SALT_MASK] - p["random_mask"]) / MASK_STEP + 1.0).clip(0.0, 1.0)
    return TileLayout(
        row_offset=(row_ids * p["position_offset"]) % 1.0,
        jitter_x=(2.0 * u[SALT_JITTER_X] - 1.0) * p["position_random"],
        jitter_y=(2.0 * u[SALT_JITTER_Y] - 1.0) * p["position_random"],
        half_x=0.5 * size * (1.0 - p.get("interstice_x", 0.0)) / nx,
        half_y=0.5 * size * (1.0 - p.get("interstice_y", 0.0)) / ny,
        angle=2.0 * math.pi * (2.0 * u[SALT_ROTATION] - 1.0) * p["rotation_random"],
        luminance=keep * random_factor(u[SALT_LUMINANCE], p["luminance_random"]),
    )


Arrays = list[np.ndarray]


@dataclass(frozen=True)
class PatternFrame:
    """What a pattern asks of the engine, per tile: factors on the local coordinates (gx, gy),
    the half-size of its support in units of the tile's half-size, and extra arrays that reach
    `TilePattern.value` gathered per pixel."""

    scale_x: np.ndarray | float = 1.0
    scale_y: np.ndarray | float = 1.0
    support_x: np.ndarray | float = 1.0
    support_y: np.ndarray | float = 1.0
    extras: Arrays = field(default_factory=list)


PatternValue = Callable[[torch.Tensor, torch.Tensor, list[torch.Tensor]], torch.Tensor]


@dataclass(frozen=True)
class TilePattern:
    """How one pattern shape plugs into the tile engine.

    `frame(params, half_x, half_y, cos, sin, res)` gives the per-tile `PatternFrame`;
    `value(gx, gy, extras)` evaluates the shape; `extent(hx, hy, cos, sin)` is the axis-aligned
    half-extent of a rotated support of half-sizes (hx, hy), which bounds the gather.
    `torch_frame` and `torch_value`, where given, are the same shape in a form that suits torch
    better (per-tile constants folded into the frame): the torch version uses them instead.
    """

    frame: Callable[..., PatternFrame]
    value: Callable[[np.ndarray, np.ndarray, Arrays], np.ndarray]
    extent: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    torch_frame: Callable[..., PatternFrame] | None = None
    torch_value: PatternValue | None = None


def _ellipse_extent(hx, hy, c, s):
    """Axis-aligned half-extent of an ellipse with half-axes (hx, hy) rotated by (cos, sin)."""
    xp = array_module(c)
    return xp.hypot(hx * c, hy * s), xp.hypot(hx * s, hy * c)


def _box_extent(hx, hy, c, s):
    """Axis-aligned half-extent of a rectangle with half-sizes (hx, hy) rotated by (cos, sin)."""
    c, s = abs(c), abs(s)
    return hx * c + hy * s, hx * s + hy * c


def _paraboloid_frame(p: Params, hx, hy, c, s, res: int) -> PatternFrame:
    return PatternFrame()


def _paraboloid_value(gx: np.ndarray, gy: np.ndarray, extras: Arrays) -> np.ndarray:
    return shapes.paraboloid(gx, gy)


def _brick_frame(p: Params, hx, hy, c, s, res: int) -> PatternFrame:
    """Per-axis bevels of at least AA_BEVEL_PX pixels, through the one bevel `shapes.brick` takes.

    A hard-edged square aliases and changes with resolution, so on an axis where the requested
    bevel `var` (pattern_specific) is narrower than the floor, the band gets the floor's width
    var_a and moves outwards by grow_a = (var_a − var)/2: its half-height contour stays where
    `var` puts it, so the tile keeps its apparent size at every resolution. `shapes.brick`'s
    band of the shared width v = min(var_x, var_y), evaluated at a' = ρ·a + 1 − ρ·(1 + grow_a)
    with a = |g_a| and ρ = v/var_a, is exactly that band: ρ scales g_a (folded into the frame)
    and the constant is added after the absolute value.
    """
    xp = array_module(hx)
    spread = abs(c) + abs(s)  # a pixel's footprint projected on a rotated tile axis
    var = p["pattern_specific"]
    var_x = xp.maximum(var, AA_BEVEL_PX * spread / (res * hx)).clip(0.0, 1.0)
    var_y = xp.maximum(var, AA_BEVEL_PX * spread / (res * hy)).clip(0.0, 1.0)
    shared = xp.minimum(var_x, var_y)
    rho_x, rho_y = shared / var_x, shared / var_y
    grow_x, grow_y = 0.5 * lower_bound(var_x - var, 0.0), 0.5 * lower_bound(var_y - var, 0.0)
    return PatternFrame(
        scale_x=rho_x, scale_y=rho_y, support_x=1.0 + grow_x, support_y=1.0 + grow_y,
        extras=[1.0 - rho_x * (1.0 + grow_x), 1.0 - rho_y * (1.0 + grow_y), shared],
    )


def on_support(fn: Callable[..., np.ndarray], on: np.ndarray, *arrays: np.ndarray) -> np.ndarray:
    """fn(*arrays) where the boolean `on` holds and 0 elsewhere, evaluating `fn` on those elements
    only (found once)."""
    index = np.flatnonzero(on)
    out = np.zeros(on.shape, arrays[0].dtype)
    out.ravel()[index] = fn(*(a.ravel()[index] for a in arrays))
    return out


def _brick_value(gx: np.ndarray, gy: np.ndarray, extras: Arrays) -> np.ndarray:
    """`shapes.brick` on the tile's support only: it is 0 elsewhere and its cubic band costs far
    more per pixel than selecting the few pixels one tile covers (numpy; the torch version
    evaluates `_brick_torch_value` everywhere instead, which is cheaper there)."""
    shift_x, shift_y, var = extras
    ax, ay = abs(gx) + shift_x, abs(gy) + shift_y
    # The shifts are ≥ −½ (ρ ≤ 1, grow ≤ ½), so a ≥ −½ and the support |a| ≤ 1 is a ≤ 1: two
    # passes over the image fewer than `shapes.inside`.
    on = np.maximum(ax, ay) <= 1.0
    return on_support(lambda a, b, v: shapes.brick(lower_bound(a, 0.0), lower_bound(b, 0.0), v), on, ax, ay, var)


def _brick_torch_frame(p: Params, hx, hy, c, s, res: int) -> PatternFrame:
    """`_brick_frame` with the cubic band's per-tile constants folded in: `shapes.brick`'s band
    of a = |g| + shift is of t = (a − (1 − var))·2/var − 1 = |g·k| + 1 − (1 − shift)·k with
    k = 2/var, so the frame scales g by k and the extras are the offsets 1 − (1 − shift)·k."""
    frame = _brick_frame(p, hx, hy, c, s, res)
    shift_x, shift_y, var = frame.extras
    k = 2.0 / lower_bound(var, 1e-6)
    return PatternFrame(scale_x=frame.scale_x * k, scale_y=frame.scale_y * k, support_x=frame.support_x,
                        support_y=frame.support_y, extras=[1.0 - (1.0 - shift_x) * k, 1.0 - (1.0 - shift_y) * k])


def _brick_torch_value(hx: torch.Tensor, hy: torch.Tensor, extras: list[torch.Tensor]) -> torch.Tensor:
    """`shapes.brick` from `_brick_torch_frame`'s coordinates at every pixel, no support to find:
    the band 0.25·t³ − 0.75·t + 0.5 = (t − 1)²·(t + 2)/4 with t clipped to [−1, 1] is 1 inside
    the bevel and exactly 0 from the tile's edge (t = 1) outwards, where `shapes.brick` masks."""
    in_place = not (hx.requires_grad or hy.requires_grad or any(e.requires_grad for e in extras))
    bands = []
    for h, offset in zip((hx, hy), extras):
        if in_place:
            t = h.abs_().add_(offset).clamp_(-1.0, 1.0)
            bands.append((t - 1.0).square_().mul_(t.add_(2.0)))
        else:
            t = (h.abs() + offset).clamp(-1.0, 1.0)
            bands.append((t - 1.0).square() * (t + 2.0))
    return bands[0].mul_(bands[1]).mul_(1.0 / 16.0) if in_place else bands[0] * bands[1] * (1.0 / 16.0)


PARABOLOID = TilePattern(_paraboloid_frame, _paraboloid_value, _ellipse_extent)
BRICK = TilePattern(_brick_frame, _brick_value, _box_extent, _brick_torch_frame, _brick_torch_value)


class TileGenerator(Generator):
    """The Tile Generator with a fixed pattern shape; see the module docstring."""

    def __init__(self, name: str, pattern: TilePattern, space: ParamSpace, description: str) -> None:
        self.name = name
        self.pattern = pattern
        self.space = space
        self.description = description

    def _render(self, p: Params, res: int, seed: int) -> np.ndarray:
        layout = tile_layout(p, seed)
        ny, nx = layout.shape
        cos, sin = np.cos(layout.angle), np.sin(layout.angle)
        half_x, half_y = np.maximum(layout.half_x, 1e-9), np.maximum(layout.half_y, 1e-9)
        frame = self.pattern.frame(p, half_x, half_y, cos, sin, res)

        # How far (in cells) any visible tile reaches from its nominal centre: it decides which
        # candidate tiles a pixel must visit, K per axis (K = ⌊2·reach⌋ + 1).
        ext_x, ext_y = self.pattern.extent(half_x * frame.support_x, half_y * frame.support_y, cos, sin)
        live = layout.luminance > 0
        reach_x = float(np.max(np.abs(layout.jitter_x) + ext_x * nx, where=live, initial=0.0))
        reach_y = float(np.max(np.abs(layout.jitter_y) + ext_y * ny, where=live, initial=0.0))
        k_x, k_y = int(2 * reach_x) + 1, int(2 * reach_y) + 1

        # Local frame g = M (p − c) with M = diag(1/hx, 1/hy) · R(−angle); g is affine in the
        # pixel's y, so per (tile row, x) tables hold g at y = 0 and ∂g/∂y, and each pixel row
        # picks its table row: no per-pixel gather from the 2-D tile grid.
        m00, m01 = frame.scale_x * cos / half_x, frame.scale_x * sin / half_x
        m10, m11 = -frame.scale_y * sin / half_y, frame.scale_y * cos / half_y
        x = (np.arange(res) + 0.5) / res
        y = x.astype(np.float32)[:, None]
        base_row = np.floor(x * ny + reach_y).astype(np.int64)  # per pixel row
        rows = np.arange(base_row.min() - k_y + 1, base_row.max() + 1)  # unwrapped tile rows
        wrapped_rows = rows % ny
        offset = layout.row_offset[wrapped_rows][:, None]
        base_col = np.floor(x[None, :] * nx - offset + reach_x).astype(np.int64)
        centre_y = rows[:, None] / ny

        out = np.zeros((res, res), np.float32)
        for dk in range(k_x):
            cols = base_col - dk
            tile = (wrapped_rows[:, None], cols % nx)
            cx = (cols + offset + layout.jitter_x[tile]) / nx
            cy = centre_y + layout.jitter_y[tile] / ny
            dx = x[None, :] - cx
            tables = [
                m00[tile] * dx - m01[tile] * cy, m01[tile],
                m10[tile] * dx - m11[tile] * cy, m11[tile],
                layout.luminance[tile],
                *(e[tile] for e in frame.extras),
            ]
            tables = [t.astype(np.float32) for t in tables]
            for dj in range(k_y):
                pick = base_row - dj - rows[0]
                gx0, gx_y, gy0, gy_y, lum, *rest = (t[pick] for t in tables)
                value = self.pattern.value(gx0 + gx_y * y, gy0 + gy_y * y, rest)
                np.maximum(out, value * lum, out=out)
        return out

    def _render_torch_groups(self, parts: list[ParamGroup], res: int, seed: int) -> torch.Tensor:
        """`_render`'s gather for a whole batch in one vectorised pass: the counts are per-item
        tensors and the tile grids are padded to the batch's largest (`padded_uniforms`); the
        candidate tiles are those of the batch's widest reach, a superset of each item's own, so
        every item keeps the exact maximum of its tiles."""
        batch = ungroup(parts)
        p = {name: value[:, None, None] for name, value in batch.continuous.items()}  # (b, 1, 1)
        nx, ny = batch.discrete["x_amount"][:, None, None], batch.discrete["y_amount"][:, None, None]
        device, dtype = p["scale"].device, p["scale"].dtype
        u = padded_uniforms(parts, batch.group, seed, device)
        most_y, most_x = u[SALT_MASK].shape[1:]
        layout = place_tiles(p, u, torch.arange(most_y, dtype=dtype, device=device)[:, None], (nx, ny))
        cos, sin = torch.cos(layout.angle), torch.sin(layout.angle)
        half_x, half_y = lower_bound(layout.half_x, 1e-9), lower_bound(layout.half_y, 1e-9)
        frame = (self.pattern.torch_frame or self.pattern.frame)(p, half_x, half_y, cos, sin, res)

        with torch.no_grad():  # each item's reach, widened by REACH_MARGIN cells against rounding
            ext_x, ext_y = self.pattern.extent(half_x * frame.support_x, half_y * frame.support_y, cos, sin)
            live = layout.luminance > 0
            reach_x = torch.where(live, layout.jitter_x.abs() + ext_x * nx, 0.0).flatten(1).amax(1) + REACH_MARGIN
            reach_y = torch.where(live, layout.jitter_y.abs() + ext_y * ny, 0.0).flatten(1).amax(1) + REACH_MARGIN
            k_x, k_y = (2 * reach_x).long() + 1, (2 * reach_y).long() + 1  # candidates per axis, per item
        most_k_y = int(k_y.max())

        m00, m01 = frame.scale_x * cos / half_x, frame.scale_x * sin / half_x
        m10, m11 = -frame.scale_y * sin / half_y, frame.scale_y * cos / half_y
        per_tile = [m00, m01, m10, m11, layout.luminance, *frame.extras]
        per_tile = torch.stack([t.expand_as(layout.luminance) for t in per_tile], dim=1).flatten(2)  # (b, T, ny·nx)
        x = (torch.arange(res, dtype=dtype, device=device) + 0.5) / res
        # Per item, the unwrapped tile rows its pixel rows can see: `first` + 0..span−1 (room for
        # the batch's most candidate rows, which a chunk of items may use).
        base_row = torch.floor(x * ny[:, 0] + reach_y[:, None]).long()  # (b, res) per pixel row
        first = base_row.min(dim=1, keepdim=True).values - (most_k_y - 1)
        span = int((base_row.max(dim=1, keepdim=True).values - first).max()) + 1
        rows = first + torch.arange(span, device=device)  # (b, R) unwrapped tile rows
        wrapped_rows = rows % ny[:, 0].long()
        offset = layout.row_offset.expand(-1, -1, 1).gather(1, wrapped_rows[:, :, None])  # (b, R, 1)
        base_col = torch.floor(x * nx - offset.detach() + reach_x[:, None, None]).long()  # (b, R, res)
        centre_y = rows[:, :, None] / ny

        tables = []  # per candidate column dk: (b·R, res) tables of g's affine coefficients and the extras
        for dk in range(int(k_x.max())):
            cols = base_col - dk
            tile = (wrapped_rows[:, :, None] * most_x + cols % nx.long()).flatten(1)  # (b, R·res) into the grid
            at = per_tile.gather(2, tile[:, None, :].expand(-1, per_tile.shape[1], -1)).unflatten(2, cols.shape[1:])
            jitter_x = layout.jitter_x.flatten(1).gather(1, tile).view_as(cols)
            jitter_y = layout.jitter_y.flatten(1).gather(1, tile).view_as(cols)
            dx = x - (cols + offset + jitter_x) / nx
            cy = centre_y + jitter_y / ny
            a00, a01, a10, a11, lum, *extras = at.unbind(1)
            tables.append([t.flatten(0, 1) for t in (a00 * dx - a01 * cy, a01, a10 * dx - a11 * cy, a11, lum, *extras)])
        items = torch.arange(len(rows), device=device)[:, None] * span
        picks = [(items + base_row - dj - first).flatten() for dj in range(most_k_y)]  # (b·res) into (b·R)
        y = x.repeat(len(rows))[:, None]  # each pixel row's y, (b·res, 1)
        return blend(tables, picks, y, k_x.tolist(), k_y.tolist(), res, self.pattern.torch_value or self.pattern.value)

def blend(tables: list[list[torch.Tensor]], picks: list[torch.Tensor], y: torch.Tensor, k_x: list[int],
          k_y: list[int], res: int, value_of: PatternValue) -> torch.Tensor:
    """The max over the candidate tiles (one table set per column, one pick per row) of the
    pattern `value_of` times the tile's luminance: (b, res, res), in chunks of whole images
    (`compose_in_chunks`), each chunk with the most candidates (`k_x`, `k_y` per item) of its items."""
    grad = any(t.requires_grad for columns in tables for t in columns)

    def chunk(_k: int, within: slice, out: torch.Tensor | None) -> torch.Tensor:
        items = slice(within.start // res, within.stop // res)
        y_rows, blended = y[within], None
        for columns in tables[:max(k_x[items])]:
            for pick in picks[:max(k_y[items])]:
                blended = with_candidate(blended, columns, pick[within], y_rows, value_of, out)
        return blended

    return compose_in_chunks(len(picks[0]), res, tables[0][0], grad, chunk)


def with_candidate(blended: torch.Tensor | None, columns: list[torch.Tensor], rows: torch.Tensor, y: torch.Tensor,
                   value_of: PatternValue, out: torch.Tensor | None) -> torch.Tensor:
    """`blended` (None before the first candidate) with one candidate tile, the pattern evaluated at
    every pixel of the chunk; in place into `out` when it is given (None while a gradient is recorded). A
    function of its own so that a candidate's temporaries are freed before the next one's are
    made: those reuse the memory while it is in cache (measured on a 16-image 256² batch: with two
    candidates' temporaries alive at once, its index_selects took 4× as long, the render 10% more)."""
    gx0, gx_y, gy0, gy_y, lum, *rest = (t.index_select(0, rows) for t in columns)
    value = value_of(gx0.addcmul_(gx_y, y), gy0.addcmul_(gy_y, y), rest)
    if out is None:
        value = value * lum
        return value if blended is None else torch.maximum(blended, value)
    value = value.mul_(lum)
    if blended is None:  # values are ≥ 0: the first candidate is its max with the background
        return out.copy_(value)
    return torch.maximum(blended, value, out=blended)  # nothing to differentiate: in place


def padded_uniforms(parts: list[ParamGroup], group: torch.Tensor, seed: int, device: torch.device
                    ) -> dict[int, torch.Tensor]:
    """Each item's `tile_uniforms`, (b, ny, nx) per salt, padded to the batch's largest counts.
    The padding is never gathered; its mask uniform is −1, so a padded tile is masked (luminance 0)
    and never widens the reach."""
    per_group = [tile_uniforms_torch(seed, g.discrete["x_amount"], g.discrete["y_amount"], device) for g in parts]
    salts = list(per_group[0])
    padded = padded_by_item([[u[salt] for salt in salts] for u in per_group], group,
                            fills=[-1.0 if salt == SALT_MASK else 0.0 for salt in salts])
    return dict(zip(salts, padded))


register(TileGenerator(
    "tile_paraboloid", PARABOLOID, ParamSpace(_common_specs()),
    "Tile Generator, Paraboloid pattern: a jittered grid of domes, max-blended",
))
register(TileGenerator(
    "tile_brick", BRICK, ParamSpace(_common_specs() + _brick_specs()),
    "Tile Generator, Brick pattern: a jittered grid of bevelled squares, max-blended",
))
