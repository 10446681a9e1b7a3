"""PPTBF point-process tilings: the rectangles each tiling lays on the plane (§6.3 of the notes).

A base tiling lives on an integer *block* grid. Every block owns up to `slots` parent rectangles
(centre and half-size, in lattice units where a regular cell is 1) and gives each an integer
anchor, which keys its randomness once reduced modulo the image lattice (see `lattice`).
`candidates` lists, per lattice point, the 3×3 blocks whose rectangles can be near it; the caller
gathers their rectangles from a table, which is how the evaluation stays a per-pixel gather.

`TILINGS` maps the 18 tiling indices of semiproctex v2 to a base tiling plus the subdivision
probability and the number of relaxation steps.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
import torch

from ...hashing import hash_uniform
from .lattice import reduce_anchor

SALT_COLUMN = 101
SALT_ROW = 102
SALT_BOUNDARY = 103
SALT_CASE = 104
BOUNDARY_SHIFT = 0.2  # each grid line moves by up to ±0.2, so widths vary within 1 ± 0.4
OFFSETS = torch.tensor([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], dtype=torch.int64)
CANDIDATE_BLOCKS = len(OFFSETS)  # every tiling gathers a 3×3 block neighbourhood


@dataclass(frozen=True)
class TilingContext:
    """What a tiling needs to draw its own randomness: the seed and the image lattice."""

    seed: int
    lattice: np.ndarray  # D·M, integer
    axis_periods: tuple[int, int]

    def reduce(self, anchor: np.ndarray) -> np.ndarray:
        """Anchors (…, 2) reduced modulo the image lattice: the same for a cell and its copies."""
        return reduce_anchor(anchor, self.lattice)


@dataclass
class BlockRects:
    """Parent rectangles of a block grid, arrays of shape (nby, nbx, slots, …)."""

    centre: np.ndarray
    half: np.ndarray
    anchor: np.ndarray  # int64, 1/D lattice units, not yet reduced
    valid: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # lookup tables for `candidates`


@dataclass
class BlockGrid:
    """The block range a rectangle table covers, on the evaluation device. `slots`: rows per block;
    after `cells.occupied_first` it is the most occupied cells any block has, not the tiling's bound."""

    i0: int
    j0: int
    nbx: int
    nby: int
    slots: int
    extra: dict[str, torch.Tensor]

    def block_index(self, blocks: torch.Tensor) -> torch.Tensor:
        """Table blocks (…, Q) of block coordinates `blocks` (…, Q, 2); the sentinel block outside.
        Block b holds table rows b·slots … b·slots + slots − 1."""
        bi, bj = blocks[..., 0] - self.i0, blocks[..., 1] - self.j0
        inside = (bi >= 0) & (bi < self.nbx) & (bj >= 0) & (bj < self.nby)
        return torch.where(inside, bj * self.nbx + bi, self.nbx * self.nby)

    def slot_index(self, blocks: torch.Tensor) -> torch.Tensor:
        """Table rows of every slot of `blocks` (…, Q, 2) → (…, Q·slots); the sentinel block outside."""
        block = self.block_index(blocks)
        return (block[..., None] * self.slots + torch.arange(self.slots, device=blocks.device)).flatten(-2)


def _grid(bi: np.ndarray, bj: np.ndarray, slots: int) -> tuple[np.ndarray, np.ndarray]:
    """Block indices broadcast to (nby, nbx, slots)."""
    shape = bi.shape + (slots,)
    return np.broadcast_to(bi[..., None], shape), np.broadcast_to(bj[..., None], shape)


def _floor(x: torch.Tensor) -> torch.Tensor:
    return torch.floor(x).to(torch.int64)


class BaseTiling(ABC):
    """A base tiling: geometry on a block grid plus the per-point candidate blocks."""

    name: str = ""
    family: str = ""  # contact sheets and tests group tilings by family
    period = np.eye(2)  # columns: a basis of the translations that map the geometry onto itself
    denominator = 1  # anchors are integers in 1/denominator lattice units
    slots = 1
    small_cells = False  # cells well under one unit: the notes shrink the footprint by 0.4
    cells_per_unit = 1.0  # parent cells per unit of lattice area
    to_block = np.eye(2)  # linear map from lattice to block coordinates

    def density(self, subdivision: float) -> float:
        """Expected cells per unit of lattice area when parents split with probability `subdivision`.

        Near-square parents split into four; `zoom` divides by √density so that it counts cells
        across the image for every tiling.
        """
        return self.cells_per_unit * (1.0 + 3.0 * subdivision)

    @abstractmethod
    def rects(self, bi: np.ndarray, bj: np.ndarray, ctx: TilingContext) -> BlockRects:
        """The parent rectangles of blocks (bi, bj), int arrays of shape (nby, nbx) (a meshgrid)."""

    def home(self, x: torch.Tensor, grid: BlockGrid) -> torch.Tensor:
        """The block (…, 2) whose 3×3 neighbourhood holds the rectangles near x."""
        return _floor(x)

    def candidates(self, x: torch.Tensor, grid: BlockGrid) -> torch.Tensor:
        """Candidate blocks (P, 9, 2) for lattice points x (P, 2)."""
        return self.home(x, grid)[:, None, :] + OFFSETS.to(x.device)


class Regular(BaseTiling):
    """Unit squares on the integer grid."""

    name = family = "regular"

    def rects(self, bi, bj, ctx):
        centre = np.stack([bi + 0.5, bj + 0.5], -1)[:, :, None, :]
        return BlockRects(centre, np.full_like(centre, 0.5), np.stack([bi, bj], -1)[:, :, None, :],
                          np.ones(bi.shape + (1,), bool))


class ShiftedRows(BaseTiling):
    """Rows of unit squares, row j shifted by (j mod k)/k (k = 2: running bond)."""

    family = "shifted_rows"

    def __init__(self, k: int):
        self.k = k
        self.name = f"rows_shifted_1/{k}"
        self.period = np.array([[1.0, 1.0 / k], [0.0, 1.0]])
        self.denominator = k

    def rects(self, bi, bj, ctx):
        phase = np.mod(bj, self.k)
        centre = np.stack([bi + phase / self.k + 0.5, bj + 0.5], -1)[:, :, None, :]
        anchor = np.stack([self.k * bi + phase, self.k * bj], -1)[:, :, None, :]
        return BlockRects(centre, np.full_like(centre, 0.5), anchor, np.ones(bi.shape + (1,), bool))

    def candidates(self, x, grid):
        rows = _floor(x[:, 1:2]) + torch.arange(-1, 2, device=x.device)  # (P, 3)
        cols = _floor(x[:, 0:1] - torch.remainder(rows, self.k) / self.k)
        cols = cols[:, :, None] + torch.arange(-1, 2, device=x.device)  # (P, 3, 3)
        return torch.stack([cols, rows[:, :, None].expand_as(cols)], -1).flatten(1, 2)


def _lines(first: int, count: int, period: int, seed: int, salt: int) -> np.ndarray:
    """Positions of grid lines first … first + count − 1, each moved by a hash of (index mod period)."""
    i = np.arange(first, first + count)
    return i + BOUNDARY_SHIFT * (2.0 * hash_uniform(seed, salt, np.mod(i, period)) - 1.0)


def _locate(x: torch.Tensor, lines: torch.Tensor, first: int) -> torch.Tensor:
    """Index i with lines[i] ≤ x < lines[i + 1], for lines moved less than half a cell from i.

    `lines` holds the lines of indices first, first + 1, …; points beyond it are clamped.
    """
    i = _floor(x)
    k = (i - first).clamp(0, lines.shape[-1] - 2)
    if lines.dim() > 1:  # one set of lines per point
        lo, hi = lines.gather(-1, k[..., None])[..., 0], lines.gather(-1, k[..., None] + 1)[..., 0]
    else:
        lo, hi = lines[k], lines[k + 1]
    return i - (x < lo).to(torch.int64) + (x >= hi).to(torch.int64)


class Irregular(BaseTiling):
    """An uneven grid: every column line and row line moved at random (widths 1 ± 0.4)."""

    name = family = "irregular"

    def rects(self, bi, bj, ctx):
        i0, j0, nby, nbx = int(bi[0, 0]), int(bj[0, 0]), bi.shape[0], bi.shape[1]
        gx, gy = ctx.axis_periods
        xs = _lines(i0 - 1, nbx + 3, gx, ctx.seed, SALT_COLUMN)
        ys = _lines(j0 - 1, nby + 3, gy, ctx.seed, SALT_ROW)
        x_lo, x_hi = xs[1:nbx + 1][None, :], xs[2:nbx + 2][None, :]
        y_lo, y_hi = ys[1:nby + 1][:, None], ys[2:nby + 2][:, None]
        lo = np.stack(np.broadcast_arrays(x_lo, y_lo), -1)
        hi = np.stack(np.broadcast_arrays(x_hi, y_hi), -1)
        return BlockRects(((lo + hi) / 2)[:, :, None], ((hi - lo) / 2)[:, :, None],
                          np.stack([bi, bj], -1)[:, :, None], np.ones(bi.shape + (1,), bool),
                          {"columns": xs, "rows": ys})

    def home(self, x, grid):
        i = _locate(x[:, 0], grid.extra["columns"], grid.i0 - 1)
        j = _locate(x[:, 1], grid.extra["rows"], grid.j0 - 1)
        return torch.stack([i, j], -1)


class IrregularX(BaseTiling):
    """Rows of unit height whose bricks have random widths: every vertical joint moved at random."""

    name = family = "irregular_x"

    def rects(self, bi, bj, ctx):
        i0, nbx = int(bi[0, 0]), bi.shape[1]
        cols = np.arange(i0 - 1, i0 + nbx + 2)
        ii, jj = np.meshgrid(cols, bj[:, 0], indexing="xy")
        key = ctx.reduce(np.stack([ii, jj], -1))
        joints = ii + BOUNDARY_SHIFT * (2.0 * hash_uniform(ctx.seed, SALT_BOUNDARY, key[..., 0], key[..., 1]) - 1.0)
        x_lo, x_hi = joints[:, 1:nbx + 1], joints[:, 2:nbx + 2]
        lo = np.stack([x_lo, bj.astype(np.float64)], -1)
        hi = np.stack([x_hi, bj + 1.0], -1)
        return BlockRects(((lo + hi) / 2)[:, :, None], ((hi - lo) / 2)[:, :, None],
                          np.stack([bi, bj], -1)[:, :, None], np.ones(bi.shape + (1,), bool),
                          {"joints": joints})

    def candidates(self, x, grid):
        joints = grid.extra["joints"]
        rows = _floor(x[:, 1:2]) + torch.arange(-1, 2, device=x.device)  # (P, 3)
        table_rows = (rows - grid.j0).clamp(0, joints.shape[0] - 1)
        cols = _locate(x[:, 0:1].expand_as(rows), joints[table_rows], grid.i0 - 1)
        cols = cols[:, :, None] + torch.arange(-1, 2, device=x.device)
        return torch.stack([cols, rows[:, :, None].expand_as(cols)], -1).flatten(1, 2)


class Cross(BaseTiling):
    """Basket weave: unit blocks of `nx` parallel strips, the orientation alternating like a checkerboard."""

    family = "cross"
    small_cells = True
    period = np.array([[1.0, 1.0], [1.0, -1.0]])

    def __init__(self, nx: int):
        self.nx = nx
        self.slots = nx
        self.name = f"cross_{nx}"

    def density(self, subdivision: float) -> float:
        return self.nx * (1.0 + subdivision)  # strips are elongated: they split in two

    def rects(self, bi, bj, ctx):
        r = np.arange(self.nx)
        ii, jj = _grid(bi, bj, self.nx)
        along = (r + 0.5) / self.nx
        flat = (np.mod(bi + bj, 2) == 0)[..., None]
        cx = np.where(flat, ii + 0.5, ii + along)
        cy = np.where(flat, jj + along, jj + 0.5)
        hx = np.broadcast_to(np.where(flat, 0.5, 0.5 / self.nx), cx.shape)
        hy = np.broadcast_to(np.where(flat, 0.5 / self.nx, 0.5), cx.shape)
        return BlockRects(np.stack([cx, cy], -1), np.stack([hx, hy], -1), np.stack([ii, jj], -1),
                          np.ones(ii.shape, bool))


class Bisquare(BaseTiling):
    """The Pythagorean tiling: squares of side 2/5 and 1/5, one of each per period (2, 1)/5, (−1, 2)/5.

    Five big and five small squares fill each unit block (the notes' 5×5 sub-grid). Blocks here are
    the periods (n, m), whose big square has its corner at n·(2, 1) + m·(−1, 2) fifths.
    """

    name = family = "bisquare"
    small_cells = True
    slots = 2
    cells_per_unit = 10.0
    denominator = 5
    period = np.array([[2.0, -1.0], [1.0, 2.0]]) / 5.0
    to_block = np.array([[2.0, 1.0], [-1.0, 2.0]])  # 5·period⁻¹

    def rects(self, bi, bj, ctx):
        ox, oy = 2 * bi - bj, bi + 2 * bj
        corner = np.stack([ox, oy], -1)[:, :, None, :].astype(np.float64)
        centre = np.concatenate([corner + 1.0, corner + np.array([1.5, 2.5])], axis=2) / 5.0
        half = np.broadcast_to(np.array([[0.2, 0.2], [0.1, 0.1]]), centre.shape).copy()
        anchor = np.broadcast_to(np.stack([ox, oy], -1)[:, :, None, :], centre.shape).astype(np.int64)
        return BlockRects(centre, half, anchor, np.ones(centre.shape[:3], bool))

    def home(self, x, grid):
        lam = 2.0 * x[:, 0] + x[:, 1]
        mu = -x[:, 0] + 2.0 * x[:, 1]
        # a period's squares span λ ∈ n + [0, 1.4] and μ ∈ m + [−0.4, 1]; centring the 3×3 window
        # like this keeps every square within a fifth of a unit of x
        return torch.stack([torch.ceil(lam - 1.85), torch.ceil(mu - 1.45)], -1).to(torch.int64) + 1


# The a-pavement table: 4×4 blocks cut into 1×1, 2×1, 1×2 and 3×2 tiles (one letter per tile).
PAVEMENT_CASES = (
    ("AAAB", "AAAB", "CCDE", "FGDE"),
    ("ABBB", "ABBB", "CCDD", "EFGG"),
    ("AABC", "DDBC", "EEEF", "EEEF"),
    ("ABCC", "ABDE", "FFFG", "FFFG"),
    ("AABB", "CDEE", "CFFF", "GFFF"),
    ("AAAB", "AAAC", "DEEC", "DFGG"),
    ("ABBC", "ADDC", "EEFG", "HHFG"),
    ("AAAB", "AAAB", "CDDD", "CDDD"),
    ("AABC", "DEBC", "DEFF", "GGHH"),
)


def pavement_tiles(case: tuple[str, ...]) -> np.ndarray:
    """(x0, y0, w, h) in quarter units for each letter of a case; each letter must be a rectangle."""
    grid = np.array([list(row) for row in case])
    tiles = []
    for letter in sorted(set(grid.ravel())):
        ys, xs = np.nonzero(grid == letter)
        x0, y0, w, h = xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1
        if w * h != len(xs):
            raise ValueError(f"pavement tile '{letter}' of {case} is not a rectangle")
        tiles.append((x0, y0, w, h))
    return np.array(tiles, dtype=np.float64)


class APavement(BaseTiling):
    """Random flagstones: each unit block is cut by one of the nine `PAVEMENT_CASES`."""

    name = family = "apavement"
    small_cells = True

    def __init__(self):
        cases = [pavement_tiles(c) for c in PAVEMENT_CASES]
        self.slots = max(len(c) for c in cases)
        self.table = np.zeros((len(cases), self.slots, 4))
        self.count = np.array([len(c) for c in cases])
        for k, c in enumerate(cases):
            self.table[k, :len(c)] = c
        sides = np.sort(np.concatenate(cases)[:, 2:4], axis=1)
        self.squares = float(np.mean(sides[:, 1] <= 1.5 * sides[:, 0]) * self.count.mean())
        self.cells_per_unit = float(self.count.mean())

    def density(self, subdivision: float) -> float:
        return self.cells_per_unit + subdivision * (self.cells_per_unit + 2.0 * self.squares)

    def rects(self, bi, bj, ctx):
        key = ctx.reduce(np.stack([bi, bj], -1))
        case = np.minimum((len(self.count) * hash_uniform(ctx.seed, SALT_CASE, key[..., 0], key[..., 1])
                           ).astype(np.int64), len(self.count) - 1)
        tiles = self.table[case]  # (nby, nbx, slots, 4)
        ii, jj = _grid(bi, bj, self.slots)
        centre = np.stack([ii + (tiles[..., 0] + tiles[..., 2] / 2) / 4,
                           jj + (tiles[..., 1] + tiles[..., 3] / 2) / 4], -1)
        half = tiles[..., 2:4] / 8.0
        valid = np.arange(self.slots) < self.count[case][..., None]
        return BlockRects(centre, half, np.stack([ii, jj], -1), valid)


@dataclass(frozen=True)
class TilingType:
    """One of the 18 tiling indices: a base tiling, subdivision probability and relaxation steps."""

    base: BaseTiling
    subdivision: float = 0.0
    relaxation: int = 0

    @property
    def family(self) -> str:
        return self.base.family

    @property
    def density(self) -> float:
        return self.base.density(self.subdivision)


_REGULAR, _IRREGULAR, _IRREGULAR_X = Regular(), Irregular(), IrregularX()
_CROSS2, _CROSS3, _BISQUARE, _PAVEMENT = Cross(2), Cross(3), Bisquare(), APavement()

TILINGS: tuple[TilingType, ...] = (
    TilingType(_REGULAR),
    TilingType(_REGULAR, 0.5),
    TilingType(_REGULAR, 1.0, 5),
    TilingType(_REGULAR, 0.5, 5),
    TilingType(ShiftedRows(2)),
    TilingType(ShiftedRows(3)),
    TilingType(_IRREGULAR),
    TilingType(_IRREGULAR, 0.5),
    TilingType(_IRREGULAR_X),
    TilingType(_IRREGULAR_X, 0.5),
    TilingType(_CROSS2),
    TilingType(_CROSS2, 0.5),
    TilingType(_CROSS3),
    TilingType(_CROSS3, 0.5),
    TilingType(_BISQUARE),
    TilingType(_BISQUARE, 0.5),
    TilingType(_PAVEMENT),
    TilingType(_PAVEMENT, 0.5),
)
