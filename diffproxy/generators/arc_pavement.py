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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator
from .hashing import hash_uniform, random_factor

#: Arc radius in group units: a quarter circle whose chord is one column (½) wide.
ARC_RADIUS = math.sqrt(2.0) / 4.0
#: Horizontal shift of the pattern, in groups: the image border cuts arcs mid-way rather than
#: running along a column edge.
BORDER_SHIFT = 0.125
#: Salts of the per-brick (and per-joint) random numbers.
SALT_JOINT, SALT_WIDTH, SALT_HEIGHT, SALT_COLOR = range(11, 15)
#: Stand-in half-extent for the brick edges that the column edge replaces (end bricks).
_OPEN = 1e3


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


def brick_tables(p: Params, groups: int, seed: int) -> BrickTables:
    """Draw every brick of the image from hashes of its (group, parity, row, brick index)."""
    n, rows_per_group = int(p["pattern_amount"]), int(p["arcs_amount"])
    row, col, slot = np.meshgrid(np.arange(rows_per_group * groups), np.arange(2 * groups),
                                 np.arange(n + 2), indexing="ij")
    row_in_group = row % rows_per_group
    odd = row_in_group % 2
    keys = (col // 2, row // rows_per_group, col % 2, row_in_group, slot)

    def u(salt: int) -> np.ndarray:
        return hash_uniform(seed, *keys, salt)

    slots = n + odd  # odd rows: one more brick, with halves at the arc ends
    jitter = (u(SALT_JOINT) - 0.5) * p["global_pattern_width_random"]
    joint = np.where((slot > 0) & (slot < slots), slot + jitter, slot).astype(np.float64)
    right_joint = np.concatenate([joint[..., 1:], joint[..., -1:] + 1.0], axis=-1)
    centre = 0.5 * (joint + right_joint)
    half = 0.5 * p["pattern_width"] * p["pattern_scale"] * random_factor(u(SALT_WIDTH), p["pattern_width_random"])
    extent = half * (right_joint - joint)
    along = np.clip((centre - 0.5 * odd) / n, 0.0, 1.0)  # brick centre along its arc, 0 … 1
    squash = random_factor(0.5 - 0.5 * np.cos(2.0 * math.pi * along), p["pattern_height_decrease"])
    return BrickTables(
        joint=joint,
        centre=centre,
        left=np.where(slot == 0, _OPEN, extent),
        right=np.where(slot == slots - 1, _OPEN, extent),
        gap=(right_joint - joint) - 2.0 * extent,
        half_height=0.5 * p["pattern_height"] * p["pattern_scale"] * squash
        * random_factor(u(SALT_HEIGHT), p["pattern_height_random"]),
        luminance=random_factor(u(SALT_COLOR), p["color_random"]),
    )


def _coverage(lo: np.ndarray, hi: np.ndarray, gap: np.ndarray) -> np.ndarray:
    """Box-filter coverage, along one axis, of a brick spanning [lo, hi] (in pixels from the pixel
    centre) and of its neighbours beyond mortar of width `gap` on either side.

    Counting the neighbours keeps a joint thinner than a pixel as light as it should be: the
    pixel straddling it is mostly brick, on both sides (the neighbours are taken to mirror the
    brick, which only errs in the shade of that one pixel).
    """
    own = np.minimum(hi, 0.5) - np.maximum(lo, -0.5)
    return np.clip(own, 0.0, 1.0) + np.clip(lo - gap + 0.5, 0.0, 1.0) + np.clip(0.5 - hi - gap, 0.0, 1.0)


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
        bricks = brick_tables(p, g, seed)
        joint, centre, left, right, gap, half_height, luminance = (
            getattr(bricks, f).ravel().astype(np.float32)
            for f in ("joint", "centre", "left", "right", "gap", "half_height", "luminance"))
        pixel = (np.arange(res) + 0.5) / res

        # Per column: which arc, the offset from its centre, the arc's height and slope.
        u = pixel * g + BORDER_SHIFT
        column = np.floor(2.0 * u)
        lx = u - 0.5 * (column + 0.5)
        col = column.astype(np.int64) % (2 * g)
        arc = np.sqrt(ARC_RADIUS**2 - lx**2)
        junction_px = (0.25 - np.abs(lx)) * res / g  # distance to the column edge, in pixels
        slot_len = 0.5 * math.pi * ARC_RADIUS / n  # arc length of one slot, group units
        mortar_px = 0.5 * (1.0 - p["pattern_width"] * p["pattern_scale"]) * slot_len * res / g
        junction = _coverage(-np.inf, junction_px - mortar_px, 2.0 * mortar_px).astype(np.float32)
        px_row = (res / (a * g)) / np.sqrt(1.0 + (lx / arc) ** 2)  # pixels per row, across the arc

        # Per pixel: the band (arc row) and the position q ∈ [0, 1) across it. Bands run from
        # below the image's first row of arcs to past its last; small per-band tables give each
        # band's wrapped row (as an offset into the brick tables) and whether it is staggered.
        w = (a * (pixel[:, None] * g - arc[None, :]) - 0.5 * (col % 2)[None, :]).astype(np.float32)
        band = np.floor(w)
        q = w - band
        first_band = math.floor(-a * ARC_RADIUS - 0.5) - 1
        rows = np.arange(first_band, a * g + 1) % (a * g)
        stride = n + 2
        band_index = band.astype(np.int32) - first_band
        base = (rows * (2 * g * stride)).astype(np.int32)[band_index] + (col * stride).astype(np.int32)[None, :]
        odd = ((rows % a) % 2).astype(np.int32)[band_index]

        # Angle about the row's arc centre → t, the position along the row in slots.
        rise = arc.astype(np.float32)[None, :] + (q - np.float32(0.5)) / np.float32(a)
        lx32 = lx.astype(np.float32)[None, :]
        t = (np.float32(0.75 * math.pi) - np.arctan2(rise, lx32)) * np.float32(n / (0.5 * math.pi))
        t += np.float32(0.5) * odd
        px_slot = np.float32(0.5 * math.pi * res / (n * g)) * np.sqrt(lx32 * lx32 + rise * rise)  # px per slot

        # Slot b holds t ∈ [joint_b, joint_{b+1}); joints stay within ½ slot of their integers.
        nearest = np.clip(np.rint(t).astype(np.int32), 0, n + 1)
        slot = nearest - (t < joint[base + nearest])
        index = base + np.clip(slot, 0, (n - 1) + odd)

        offset = t - centre[index]
        along = _coverage(-(left[index] + offset) * px_slot, (right[index] - offset) * px_slot,
                          gap[index] * px_slot)
        height, rise_in_row = half_height[index], q - np.float32(0.5)
        px_row32 = px_row.astype(np.float32)[None, :]
        across = _coverage((-height - rise_in_row) * px_row32, (height - rise_in_row) * px_row32,
                           (np.float32(1.0) - 2 * height) * px_row32)
        return along * across * junction[None, :] * luminance[index]


register(ArcPavement())
