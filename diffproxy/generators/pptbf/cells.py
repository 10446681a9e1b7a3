"""The table of PPTBF cells of one image: rectangles, subdivision, jittered and relaxed feature points.

The table covers every block the image's pixels can reach, plus a margin for neighbour searches,
and is small (hundreds to a few thousand cells), so everything per cell is computed once here and
gathered per pixel afterwards. Each cell is keyed by its anchor reduced modulo the image lattice,
its slot in the block and its subdivision child; hashing that key gives a cell and its periodic
copies the same random numbers, which makes the pattern tile.

Empty slots, and one sentinel block of empty slots at the end that every out-of-table lookup lands
on, hold a point `FAR` away, so they are never among the nearest points and need no masks.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from ...hashing import hash_uniform
from .lattice import axis_periods, integer_lattice
from .scalars import Scalar, linear_in, plain
from .tilings import BlockGrid, TilingContext, TilingType

SALT_SUBDIVIDE = 201
SALT_CUT = 202
SALT_JITTER = 203
SQUARE_LIMIT = 1.5  # cells more elongated than this split in two, the others in four
SPLIT_SPREAD = 0.18  # four-way cuts at 0.5 ± 0.18 of the cell
RELAX_STEP = 0.05
RELAX_NEIGHBOURS = 3
JITTER_REACH = 0.9  # feature points stay within 0.9 of the half-size from the centre
INNER_MARGIN = 2  # blocks beyond the image's own that pixels can reach (home block ± 1, then ± 1)
FAR = 1.0e4  # where empty slots put their point: farther than any real neighbour


@dataclass
class CellTable:
    """Cells of one image on the evaluation device; row r of every tensor is one cell slot.

    The N rows are the grid's slots plus the sentinel block's; empty slots and the sentinel are at `FAR`.
    """

    grid: BlockGrid
    point: torch.Tensor  # (N, 2) feature points
    centre: torch.Tensor  # (N, 2)
    half: torch.Tensor  # (N, 2)
    inner: torch.Tensor  # (N,) bool: cells that can be the nearest cell of a pixel
    key: np.ndarray  # (N, 4) int64: reduced anchor, slot, subdivision child
    seed: int

    def draw(self, salt: int, count: int) -> torch.Tensor:
        """`count` uniform numbers in [0, 1) per cell, (N, count), keyed by the cell and `salt`."""
        k = self.key
        u = hash_uniform(self.seed, salt, k[:, 0:1], k[:, 1:2], k[:, 2:3], k[:, 3:4], np.arange(count)[None])
        return torch.as_tensor(u, dtype=torch.float32, device=self.point.device)

    def neighbours(self, x: torch.Tensor, tiling: TilingType) -> torch.Tensor:
        """Table rows (P, S) of the cells of the 3×3 blocks around lattice points x (P, 2)."""
        return self.grid.slot_index(tiling.base.candidates(x, self.grid))

    def neighbour_blocks(self, x: torch.Tensor, tiling: TilingType) -> torch.Tensor:
        """Table blocks (P, 9) of the 3×3 blocks around lattice points x (P, 2): `neighbours` is
        their slots in order, S = 9·slots."""
        return self.grid.block_index(tiling.base.candidates(x, self.grid))


def take(table: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
    """table[rows] for a (N, …) table and integer rows of any shape (index_select: several times faster)."""
    return table.index_select(0, rows.flatten()).view(*rows.shape, *table.shape[1:])


def _block_range(tiling: TilingType, m: np.ndarray, offset: np.ndarray, margin: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest block index reached by the image parallelogram M·[0, 1]² + offset, ± margin."""
    corners = m @ np.array([[0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]]) + offset[:, None]
    corners = tiling.base.to_block @ corners
    lo, hi = np.floor(corners.min(axis=1)).astype(np.int64), np.floor(corners.max(axis=1)).astype(np.int64)
    return lo - margin, hi + margin


def _subdivide(centre: np.ndarray, half: np.ndarray, valid: np.ndarray, key: np.ndarray, seed: int,
               probability: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Split parent cells (Np, …) into four child slots (Np, 4, …), keeping the parent in slot 0.

    With `probability`, a near-square cell is cut into four at 0.5 ± 0.18 on each axis and an
    elongated one into two across its long axis, between 0.4 and 0.6.
    """
    k = [key[:, i:i + 1] for i in range(4)]
    split = (hash_uniform(seed, SALT_SUBDIVIDE, *k)[:, 0] < probability) & valid
    u = hash_uniform(seed, SALT_CUT, *k, np.arange(2)[None])
    lo, hi = centre - half, centre + half
    square = half.max(axis=1) <= SQUARE_LIMIT * half.min(axis=1)
    cut = np.where(square[:, None], centre + 2 * SPLIT_SPREAD * half * (2 * u - 1),
                   lo + 2 * half * (0.4 + 0.2 * u[:, :1]))
    long_x = half[:, 0] >= half[:, 1]
    c_lo, c_hi = np.empty((len(centre), 4, 2)), np.empty((len(centre), 4, 2))
    for child, (right, top) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
        c_lo[:, child] = np.stack([np.where(right, cut[:, 0], lo[:, 0]), np.where(top, cut[:, 1], lo[:, 1])], -1)
        c_hi[:, child] = np.stack([np.where(right, hi[:, 0], cut[:, 0]), np.where(top, hi[:, 1], cut[:, 1])], -1)
    # an elongated cell is cut once, across its long axis, into children 0 and 1
    along = np.where(long_x[:, None], 0, 1)
    two_lo = np.stack([lo, lo], 1).copy()
    two_hi = np.stack([hi, hi], 1).copy()
    rows = np.arange(len(centre))
    two_hi[rows, 0, along[:, 0]] = cut[rows, along[:, 0]]
    two_lo[rows, 1, along[:, 0]] = cut[rows, along[:, 0]]
    c_lo[~square, :2], c_hi[~square, :2] = two_lo[~square], two_hi[~square]
    child_valid = np.where(square[:, None], True, np.arange(4) < 2) & split[:, None]
    # cells left whole keep their rectangle in slot 0
    c_lo[~split, 0], c_hi[~split, 0] = lo[~split], hi[~split]
    child_valid[~split, 0] = valid[~split]
    code = np.where(split[:, None], 1 + np.arange(4), 0)
    child_key = np.concatenate([np.repeat(key[:, None, :3], 4, axis=1), code[..., None]], -1)
    return (c_lo + c_hi) / 2, (c_hi - c_lo) / 2, child_valid, child_key


def _relax(table: CellTable, tiling: TilingType) -> None:
    """Move feature points apart: steps of 0.05 away from their 3 nearest neighbours, kept in their cell."""
    rows = table.neighbours(table.point, tiling)
    other = rows != torch.arange(len(rows), device=rows.device)[:, None]
    real = table.point[:, :1] < FAR / 2
    lo = table.centre - 0.95 * table.half
    hi = table.centre + 0.95 * table.half
    for _ in range(tiling.relaxation):
        diff = table.point[:, None, :] - take(table.point, rows)
        dist = torch.where(other, diff.norm(dim=-1), torch.full_like(diff[..., 0], FAR))
        near, order = dist.topk(min(RELAX_NEIGHBOURS, dist.shape[1]), dim=1, largest=False)
        away = diff.gather(1, order[..., None].expand(-1, -1, 2)) / near.clamp(min=1e-6)[..., None]
        away = torch.where((near < FAR / 2)[..., None], away, torch.zeros_like(away))
        moved = torch.minimum(torch.maximum(table.point + RELAX_STEP * away.sum(1), lo), hi)
        table.point = torch.where(real, moved, table.point)


def occupied_first(table: CellTable) -> CellTable:
    """The table with each block's occupied slots moved to its front, and every block cut to the
    most any block occupies: fewer candidates per pixel, all of them the same cells (an empty slot
    is never near).

    Subdivided tilings leave most slots empty (a subdivided a-pavement block has 32 slots, and
    around 13 of them occupied in the fullest block), and every pixel would otherwise measure its
    distance to each of them. Keys travel with their cells, so every cell keeps its random numbers.
    Done after relaxation, whose choice among equally near neighbours depends on the layout.
    """
    slots = table.grid.slots
    occupied = (table.point[:, 0] < FAR / 2).cpu().numpy().reshape(-1, slots)  # blocks, then the sentinel
    used = max(int(occupied.sum(1).max()), 1)
    if used == slots:
        return table
    order = np.argsort(~occupied, axis=1, kind="stable")[:, :used]
    rows = (order + slots * np.arange(len(order))[:, None]).reshape(-1)
    index = torch.as_tensor(rows, device=table.point.device)
    return CellTable(replace(table.grid, slots=used), table.point[index], table.centre[index], table.half[index],
                     table.inner[index], table.key[rows], table.seed)


def build_cells(tiling: TilingType, m: np.ndarray, offset: np.ndarray, seed: int, jitter: Scalar,
                device: torch.device) -> CellTable:
    """The cell table of one image whose pixels u map to lattice points M·u + offset.

    Points are linear in `jitter`, which (as a tensor) gives them its gradient.
    """
    base = tiling.base
    lattice = integer_lattice(m, base.denominator)
    ctx = TilingContext(seed, lattice, axis_periods(lattice))
    margin = INNER_MARGIN + 2 + tiling.relaxation
    lo, hi = _block_range(tiling, m, offset, margin)
    bi, bj = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="xy")
    rects = base.rects(bi, bj, ctx)
    slots = base.slots
    anchor = ctx.reduce(rects.anchor.reshape(-1, 2))
    slot = np.tile(np.arange(slots), bi.size)[:, None]
    key = np.concatenate([anchor, slot, np.zeros_like(slot)], 1)
    centre, half = rects.centre.reshape(-1, 2), rects.half.reshape(-1, 2)
    valid = rects.valid.reshape(-1)
    if tiling.subdivision > 0:
        centre, half, valid, key = (a.reshape(-1, *a.shape[2:])
                                    for a in _subdivide(centre, half, valid, key, seed, tiling.subdivision))
        slots *= 4
    u = hash_uniform(seed, SALT_JITTER, *[key[:, i:i + 1] for i in range(4)], np.arange(2)[None])
    point = centre + plain(jitter) * JITTER_REACH * half * (2.0 * u - 1.0)
    spread = JITTER_REACH * half * (2.0 * u - 1.0)  # d point / d jitter

    in_lo, in_hi = lo + margin - INNER_MARGIN, hi - margin + INNER_MARGIN
    inner = ((bi >= in_lo[0]) & (bi <= in_hi[0]) & (bj >= in_lo[1]) & (bj <= in_hi[1])).reshape(-1)
    outside = np.zeros(slots, bool)  # the sentinel block
    inner = np.append(np.repeat(inner, slots) & valid, outside)
    valid = np.append(valid, outside)[:, None]
    point = np.where(valid, np.vstack([point, np.zeros((slots, 2))]), FAR)
    centre = np.where(valid, np.vstack([centre, np.zeros((slots, 2))]), FAR)
    half = np.where(valid, np.vstack([half, np.ones((slots, 2))]), 1.0)
    key = np.vstack([key, np.zeros((slots, 4), np.int64)])
    grid = BlockGrid(int(lo[0]), int(lo[1]), bi.shape[1], bi.shape[0], slots,
                     {k: torch.as_tensor(v, dtype=torch.float32, device=device) for k, v in rects.extra.items()})
    f32 = dict(dtype=torch.float32, device=device)
    spread = torch.as_tensor(np.where(valid, np.vstack([spread, np.zeros((slots, 2))]), 0.0), **f32)
    table = CellTable(grid, linear_in(jitter, torch.as_tensor(point, **f32), spread), torch.as_tensor(centre, **f32),
                      torch.as_tensor(half, **f32), torch.as_tensor(inner, device=device), key, seed)
    if tiling.relaxation:
        _relax(table, tiling)
    return occupied_first(table)
