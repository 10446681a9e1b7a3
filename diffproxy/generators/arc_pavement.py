"""Arc Pavement (Substance): rows of segmental arcs, each row cut into bricks by angle.

A per-pixel closed form (the Material Maker way) with DiffMat's parameter semantics. Geometry, in
units of one arc group (the image holds `groups`² of them):

- a group is two columns of width ½; column c holds arcs that are quarter circles of radius
  r = √2/4 centred at x₀ = (c + ½)/2, running from 135° to 45°, so an arc spans its column;
- arcs are stacked by vertical translation, `arcs_amount` rows per group; odd columns sit half a
  row lower, so the arcs of neighbouring columns interlock;
- a row is cut into `pattern_amount` bricks by angle about its arc's centre (radial joints); odd
  rows are shifted by half a brick (one more brick, halves at the ends), as in running bond;
  `global_pattern_width_random` jitters the joints, and the column edges cut the end bricks;
- each brick is a box covering `pattern_width` of its angular slot and `pattern_height` of its
  row (× `pattern_scale`, × per-brick randomness), squashed towards the arc ends by
  `pattern_height_decrease`, with a per-brick luminance lerp(1, u, color_random).

Edges are anti-aliased by the box-filter coverage of each pixel, measured in true pixel
footprints along and across the row (joints thinner than a pixel included), so renders agree
across resolutions. The pattern is shifted right by BORDER_SHIFT so that the image border does
not run along a column edge. Per-brick random numbers are hashes of the
brick's (group, column parity, row in group, brick index), so the pattern is deterministic and
changing a count does not reshuffle the bricks that remain.

The exact torch version (`render_torch`) runs the same brick-table, pixel-geometry and shading
formulas on tensors: the coverages are clipped linear functions of the brick edges, so every
continuous parameter moves edges (or shades) with a gradient. The counts stay discrete, and so
does the choice of a pixel's slot (where the coverage on either side of a joint nearly agrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

import numpy as np
import torch

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator
from ..hashing import hash_uniform, random_factor
from .shapes import array_module, lower_bound
from .torch_params import cached_by_counts, tensors_by_counts

#: Arc radius in group units: a quarter circle whose chord is one column (½) wide.
ARC_RADIUS = math.sqrt(2.0) / 4.0
#: Horizontal shift of the pattern, in groups: the image border cuts arcs mid-way rather than
#: running along a column edge.
BORDER_SHIFT = 0.125
#: Salts of the per-brick (and per-joint) random numbers.
SALT_JOINT, SALT_WIDTH, SALT_HEIGHT, SALT_COLOR = range(11, 15)
#: Stand-in half-extent for the brick edges that the column edge replaces (end bricks).
_OPEN = 1e3
#: Pixels shaded per step by the torch version (a block that stays in cache).
SHADE_BLOCK_PIXELS = 1 << 16


def _uniformish(name: str, kind: str, low: float, high: float, default: float,
                artist: tuple[float, float], doc: str) -> ParamSpec:
    """A parameter whose artist prior is (nearly) uniform over its artist range, as the published
    DiffProxy sampler draws it: a normal four spans wide, truncated to the range."""
    lo, hi = artist
    return ParamSpec(name, kind, low, high, default, mean=0.5 * (lo + hi), std=4.0 * (hi - lo),
                     artist_low=lo, artist_high=hi, doc=doc)


SPACE = ParamSpace((
    _uniformish("pattern_amount", "int", 1, 32, 12, (4, 32), "bricks per arc"),
    _uniformish("arcs_amount", "int", 1, 20, 14, (4, 20), "arc rows per group"),
    _uniformish("pattern_scale", "float", 0.0, 1.0, 1.0, (0.9, 1.0), "scale of every brick"),
    _uniformish("pattern_width", "float", 0.0, 1.0, 0.8, (0.7, 0.9), "brick width, fraction of its slot"),
    _uniformish("pattern_height", "float", 0.0, 1.0, 0.9, (0.8, 1.0), "brick height, fraction of its row"),
    _uniformish("pattern_width_random", "float", 0.0, 1.0, 0.0, (0.0, 0.2), "per-brick width shrink"),
    _uniformish("pattern_height_random", "float", 0.0, 1.0, 0.0, (0.0, 0.2), "per-brick height shrink"),
    _uniformish("global_pattern_width_random", "float", 0.0, 1.0, 0.0, (0.0, 0.2),
                "joint jitter: random widths without bigger gaps"),
    _uniformish("pattern_height_decrease", "float", 0.0, 1.0, 0.25, (0.0, 0.5),
                "height squash towards the arc ends"),
    _uniformish("color_random", "float", 0.0, 1.0, 0.0, (0.0, 1.0), "per-brick luminance randomness"),
))


@dataclass(frozen=True)
class BrickDraws:
    """The brick grid of the whole image, (row, column, slot), before any continuous parameter:
    each brick's slot index, the slot count and stagger of its row, and its random numbers."""

    slot: np.ndarray
    slots: np.ndarray  # slots in the brick's row: pattern_amount, one more in staggered rows
    odd: np.ndarray  # 1 in staggered rows
    u_joint: np.ndarray
    u_width: np.ndarray
    u_height: np.ndarray
    u_color: np.ndarray


def brick_draws(n: int, rows_per_group: int, groups: int, seed: int) -> BrickDraws:
    """Draw every brick of the image from hashes of its (group, parity, row, brick index)."""
    row, col, slot = np.meshgrid(np.arange(rows_per_group * groups), np.arange(2 * groups),
                                 np.arange(n + 2), indexing="ij")
    row_in_group = row % rows_per_group
    odd = row_in_group % 2
    keys = (col // 2, row // rows_per_group, col % 2, row_in_group, slot)
    u_joint, u_width, u_height, u_color = (hash_uniform(seed, *keys, salt)
                                           for salt in (SALT_JOINT, SALT_WIDTH, SALT_HEIGHT, SALT_COLOR))
    return BrickDraws(slot, n + odd, odd, u_joint, u_width, u_height, u_color)


#: `brick_draws` on a device, kept per counts: hashing them costs about half a 256² render.
brick_draws_torch = tensors_by_counts(brick_draws)


@dataclass(frozen=True)
class BrickTables:
    """Per-brick values on the (row, column, slot) grid of the whole image, in slot units t
    along the arc and row units across it; looked up per pixel by a flat index."""

    joint: np.ndarray  # t of joint b (the left edge of slot b)
    centre: np.ndarray  # t of slot b's brick centre
    left: np.ndarray  # half-extent towards the left joint (_OPEN for the first brick)
    right: np.ndarray  # half-extent towards the right joint (_OPEN for the last brick)
    gap: np.ndarray  # mortar between the brick and its neighbours along the row
    half_height: np.ndarray  # half-height, in row units
    luminance: np.ndarray


def brick_tables(p: Mapping[str, Any], d: BrickDraws, n: int) -> BrickTables:
    """Every brick's geometry and shade from its draws. One formula for both paths: numbers and
    numpy draws for `render`, or (b, 1, 1, 1) tensors and tensor draws (tables get a leading
    batch axis) for `render_torch`."""
    xp = array_module(d.u_joint)
    jitter = (d.u_joint - 0.5) * p["global_pattern_width_random"]
    joint = xp.where((d.slot > 0) & (d.slot < d.slots), d.slot + jitter, d.slot)
    right_joint = xp.concatenate([joint[..., 1:], joint[..., -1:] + 1.0], axis=-1)
    centre = 0.5 * (joint + right_joint)
    half = 0.5 * p["pattern_width"] * p["pattern_scale"] * random_factor(d.u_width, p["pattern_width_random"])
    extent = half * (right_joint - joint)
    along = ((centre - 0.5 * d.odd) / n).clip(0.0, 1.0)  # brick centre along its arc, 0 … 1
    squash = random_factor(0.5 - 0.5 * xp.cos(2.0 * math.pi * along), p["pattern_height_decrease"])
    return BrickTables(
        joint=joint,
        centre=centre,
        left=xp.where(d.slot == 0, _OPEN, extent),
        right=xp.where(d.slot == d.slots - 1, _OPEN, extent),
        gap=(right_joint - joint) - 2.0 * extent,
        half_height=0.5 * p["pattern_height"] * p["pattern_scale"] * squash
        * random_factor(d.u_height, p["pattern_height_random"]),
        luminance=random_factor(d.u_color, p["color_random"]),
    )


def _coverage(lo, hi, gap):
    """Box-filter coverage, along one axis, of a brick spanning [lo, hi] (in pixels from the pixel
    centre) and of its neighbours beyond mortar of width `gap` on either side.

    Counting the neighbours keeps a joint thinner than a pixel as light as it should be: the
    pixel straddling it is mostly brick, on both sides (the neighbours are taken to mirror the
    brick, which only errs in the shade of that one pixel). Numpy arrays or torch tensors.
    """
    own = hi.clip(None, 0.5) - lower_bound(lo, -0.5)
    return own.clip(0.0, 1.0) + (lo - gap + 0.5).clip(0.0, 1.0) + (0.5 - hi - gap).clip(0.0, 1.0)


def junction_coverage(junction_px, mortar_px):
    """Coverage across a column edge `junction_px` pixels away, behind mortar `mortar_px` wide."""
    hi = junction_px - mortar_px
    return _coverage(array_module(hi).full_like(hi, -math.inf), hi, 2.0 * mortar_px)


def mortar_px(p: Mapping[str, Any], res: int, groups: int, n: int):
    """Half the mortar between bricks along a row, in pixels, where the row meets a column edge."""
    slot_len = 0.5 * math.pi * ARC_RADIUS / n  # arc length of one slot, group units
    return 0.5 * (1.0 - p["pattern_width"] * p["pattern_scale"]) * slot_len * res / groups


@dataclass(frozen=True)
class PixelGeometry:
    """Where every pixel falls in the pattern; it depends on the counts only (float32 / int32).

    `base`: the flat table offset of the pixel's (row, column) (res, res); `nearest`: the integer t
    nearest the pixel, clipped to the slots; `odd`: 1 in staggered rows; `t`: position along the
    row in slots; `px_slot`: pixels per slot there; `rise`: position across the row from its
    middle, in rows; `px_row`: pixels per row, per column (1, res); `junction_px`: distance to the
    column edge in pixels, per column (res,; float64 in numpy).
    """

    base: np.ndarray
    nearest: np.ndarray
    odd: np.ndarray
    t: np.ndarray
    px_slot: np.ndarray
    rise: np.ndarray
    px_row: np.ndarray
    junction_px: np.ndarray

    def row_block(self, top: int, stop: int, table_offset: int = 0) -> PixelGeometry:
        """Image rows top … stop − 1, with `table_offset` added to the table offsets (an image's
        place in a batch's flat tables)."""
        return replace(self, base=self.base[top:stop] + table_offset, nearest=self.nearest[top:stop],
                       odd=self.odd[top:stop], t=self.t[top:stop], px_slot=self.px_slot[top:stop],
                       rise=self.rise[top:stop])


def pixel_geometry(res: int, g: int, n: int, a: int, device: torch.device | None = None) -> PixelGeometry:
    """Each pixel's arc row, position along it (t, by angle about the row's arc centre) and across
    it, and the pixel footprints there: numpy arrays, or tensors on `device` when one is given
    (the per-column quantities and the float64 row coordinate are numpy either way)."""
    pixel = (np.arange(res) + 0.5) / res

    # Per column: which arc, the offset from its centre, the arc's height and slope.
    u = pixel * g + BORDER_SHIFT
    column = np.floor(2.0 * u)
    lx = u - 0.5 * (column + 0.5)
    col = column.astype(np.int64) % (2 * g)
    arc = np.sqrt(ARC_RADIUS**2 - lx**2)
    junction_px = (0.25 - np.abs(lx)) * res / g  # distance to the column edge, in pixels
    px_row = ((res / (a * g)) / np.sqrt(1.0 + (lx / arc) ** 2)).astype(np.float32)[None, :]  # px per row

    # Bands (arc rows) run from below the image's first row of arcs to past its last; small
    # per-band tables give each band's wrapped row (as an offset into the brick tables) and
    # whether it is staggered.
    first_band = math.floor(-a * ARC_RADIUS - 0.5) - 1
    rows = np.arange(first_band, a * g + 1) % (a * g)
    stride = n + 2
    band_base = (rows * (2 * g * stride)).astype(np.int32)
    band_odd = ((rows % a) % 2).astype(np.int32)
    col_base = (col * stride).astype(np.int32)[None, :]
    # Where each pixel sits across the arc rows, in rows (float64, then float32 as in the numpy
    # render; computed here so that devices without float64 get the same values).
    w = (a * (pixel[:, None] * g - arc[None, :]) - 0.5 * (col % 2)[None, :]).astype(np.float32)
    arc32, lx32 = arc.astype(np.float32)[None, :], lx.astype(np.float32)[None, :]
    xp = np
    if device is not None:
        xp = torch
        w, arc32, lx32, px_row, band_base, band_odd, col_base = (
            torch.from_numpy(v).to(device) for v in (w, arc32, lx32, px_row, band_base, band_odd, col_base))
        junction_px = torch.from_numpy(junction_px.astype(np.float32)).to(device)

    # Per pixel: the band and the position q ∈ [0, 1) across it.
    band = xp.floor(w)
    q = w - band
    band_index = xp.asarray(band, dtype=xp.int32) - first_band
    base = _lookup(band_base, band_index) + col_base
    odd = _lookup(band_odd, band_index)

    # Angle about the row's arc centre → t, the position along the row in slots.
    rise = arc32 + (q - np.float32(0.5)) / np.float32(a)
    t = (np.float32(0.75 * math.pi) - xp.arctan2(rise, lx32)) * np.float32(n / (0.5 * math.pi))
    t = t + np.float32(0.5) * xp.asarray(odd, dtype=xp.float32)
    px_slot = np.float32(0.5 * math.pi * res / (n * g)) * xp.sqrt(lx32 * lx32 + rise * rise)  # px per slot
    nearest = xp.asarray(xp.round(t), dtype=xp.int32).clip(0, n + 1)
    return PixelGeometry(base, nearest, odd, t, px_slot, q - np.float32(0.5), px_row, junction_px)


@cached_by_counts
def pixel_geometry_torch(res: int, g: int, n: int, a: int, device: torch.device) -> PixelGeometry:
    """`pixel_geometry` on `device`, kept per counts: it is most of a render's per-pixel work."""
    return pixel_geometry(res, g, n, a, device)


def _lookup(table, index):
    """table[index] for a flat numpy table or tensor (for tensors, the faster index_select)."""
    if isinstance(table, torch.Tensor):
        return table.index_select(0, index.reshape(-1)).reshape(index.shape)
    return table[index]


def shade(geo: PixelGeometry, bricks: BrickTables, junction, n: int):
    """The image from the pixels' geometry and the flat brick tables: each pixel's brick, its box
    coverage along and across the row, the column edge's coverage `junction` and the brick's
    luminance. Numpy arrays, or tensors whose `geo.base` carries each batch item's table offset."""
    xp = array_module(geo.t)
    # Slot b holds t ∈ [joint_b, joint_{b+1}); joints stay within ½ slot of their integers.
    later = xp.asarray(geo.t < _lookup(bricks.joint, geo.base + geo.nearest), dtype=xp.int32)
    index = geo.base + xp.minimum(lower_bound(geo.nearest - later, 0), (n - 1) + geo.odd)

    offset = geo.t - _lookup(bricks.centre, index)
    px_slot = geo.px_slot
    along = _coverage(-(_lookup(bricks.left, index) + offset) * px_slot,
                      (_lookup(bricks.right, index) - offset) * px_slot, _lookup(bricks.gap, index) * px_slot)
    height = _lookup(bricks.half_height, index)
    across = _coverage((-height - geo.rise) * geo.px_row, (height - geo.rise) * geo.px_row,
                       (1.0 - 2 * height) * geo.px_row)
    return along * across * junction * _lookup(bricks.luminance, index)


class ArcPavement(Generator):
    """Arc Pavement; see the module docstring. `groups` arc groups per image side (an integer,
    so the pattern lives on the torus)."""

    name = "arc_pavement"
    space = SPACE
    description = "Arc Pavement: rows of segmental arcs cut into bricks by angle (per-pixel closed form)"

    def __init__(self, groups: int = 1) -> None:
        self.groups = int(groups)

    def _render(self, p: Params, res: int, seed: int) -> np.ndarray:
        g, n, a = self.groups, int(p["pattern_amount"]), int(p["arcs_amount"])
        tables = brick_tables(p, brick_draws(n, a, g, seed), n)
        flat = BrickTables(**{f.name: getattr(tables, f.name).ravel().astype(np.float32) for f in fields(BrickTables)})
        geo = pixel_geometry(res, g, n, a)
        junction = junction_coverage(geo.junction_px, mortar_px(p, res, g, n)).astype(np.float32)
        return shade(geo, flat, junction[None, :], n)

    def _render_torch(self, discrete: dict[str, int], continuous: dict[str, torch.Tensor], res: int,
                      seed: int) -> torch.Tensor:
        g, n, a = self.groups, discrete["pattern_amount"], discrete["arcs_amount"]
        device = next(iter(continuous.values())).device
        batch = next(iter(continuous.values())).shape[0]

        draws = brick_draws_torch(n, a, g, seed, device)
        p = {name: value[:, None, None, None] for name, value in continuous.items()}
        tables = brick_tables(p, draws, n)
        flat = BrickTables(**{f.name: getattr(tables, f.name).reshape(-1) for f in fields(BrickTables)})
        geo = pixel_geometry_torch(res, g, n, a, device)
        junction = junction_coverage(geo.junction_px[None, :], mortar_px(p, res, g, n)[:, :, 0, 0])
        # Shade one block of an image's rows at a time: the chain of elementwise ops is bound by
        # memory traffic, so a block's intermediates should stay in cache.
        rows = max(1, SHADE_BLOCK_PIXELS // res)
        per_item = draws.slot.numel()  # table entries per image
        images = [torch.cat([shade(geo.row_block(top, top + rows, item * per_item), flat, junction[item][None, :], n)
                             for top in range(0, res, rows)]) for item in range(batch)]
        return torch.stack(images)


register(ArcPavement())
