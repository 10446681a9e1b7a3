"""One PPTBF pattern, prepared for evaluation at any point: cell table, cell polygons, kernels.

PPTBF(x) = Σ_k W_k(x)·F_k(x) over the `NEAREST_POINTS` feature points nearest to x under the cell
distance. The cell table (`cells`) holds every cell the image can reach; a point gathers the
cells of its 3×3 neighbouring blocks, measures its cell distance to each, and evaluates the
windows (`window`) and kernels (`feature`) of the nearest: in the windowed modes only the points
a window can weight (found without a sort, `PPTBFPattern.window_pairs`), their kernels only where
the window weights them. Points are processed in chunks sized to the device, in two passes
(`PPTBFPattern.at_lattice`).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import torch

from .cells import build_cells
from .distortion import distort
from .feature import FeatureShape, build_kernels, kernel_terms, unwindowed_feature, windowed_features
from .lattice import lattice_offset, snap_lattice
from .scalars import constant_in, plain, shortcut
from .space import Settings
from .tilings import CANDIDATE_BLOCKS, TILINGS
from .window import (border_radii, border_rooms, cell_distance, cellular_profile, cellular_window,
                     polygon_vertices, radial_window, start_angles)

NEAREST_POINTS = 18
WEIGHT_FLOOR = 1e-3  # window weights below this are dropped with their kernels (see `floored`)
TIE_BREAK = 1e-3  # orders plateaus of equal field by distance to the nearest point, so the cut falls between pixels
# elements of the widest per-chunk tensor (pixels × candidate cells, or × points × kernels): on CPU
# large enough that per-operation costs are small, small enough to stay in cache
CHUNK_BUDGET = {"cpu": 1 << 18, "cuda": 1 << 23}


@dataclass
class WindowPairs:
    """One chunk's (pixel, point) pairs that a window can weight, waiting for the second pass."""

    nearest: torch.Tensor  # (P,) int32: table row of each pixel's nearest point
    near: torch.Tensor  # (P,) its cell distance
    pixel: torch.Tensor  # (Q,) int32: the pixel of each pair
    row: torch.Tensor  # (Q,) int32: the table row of its point
    radius: torch.Tensor  # (Q,) their distance in the window norm
    first: torch.Tensor  # (Q,) bool: the point is the pixel's nearest


def per_pixel(count: int, pixel: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
    """Σ of the pairs' values (Q,) per pixel, (count,)."""
    return torch.zeros(count, dtype=value.dtype, device=value.device).index_add(0, pixel, value)


def floored(weight: torch.Tensor) -> torch.Tensor:
    """Window weights under `WEIGHT_FLOOR` set to 0 (their kernels are skipped), ramping up to the
    weight itself at twice the floor: no jump in the field where a weight crosses the floor."""
    return weight * (weight / WEIGHT_FLOOR - 1.0).clamp(0.0, 1.0)


@contextlib.contextmanager
def one_cpu_thread(device: torch.device) -> Iterator[None]:
    """Run the block with one intra-op torch thread when it works on the CPU.

    PPTBF evaluates many small tensors, where handing work between threads costs more than it
    gives, and on a shared machine spinning threads slow a render down several times over.
    Parallelism belongs to the caller (dataset worker processes) or to the GPU. Nested blocks
    do not touch the setting again.
    """
    before = torch.get_num_threads()
    if device.type != "cpu" or before == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def snapped_lattice(s: Settings) -> np.ndarray:
    """The image lattice M (2×2) of these settings: lattice units (tiling blocks) per image axis."""
    tiling = TILINGS[s.tiling]
    return snap_lattice(plain(s.zoom), plain(s.aspect), plain(s.rotation), tiling.base.period, tiling.density)


class PPTBFPattern:
    """The PPTBF of one parameter set and seed on `device`, ready to evaluate anywhere.

    Image positions u map to lattice points x = M·u' + offset, u' the turbulence-displaced u
    wrapped onto the torus; M is the snapped image lattice (whole periods, so the pattern tiles).    """

    def __init__(self, settings: Settings, seed: int = 0, device: str | torch.device = "cpu"):
        self.device = torch.device(device)
        with one_cpu_thread(self.device):
            self._prepare(settings, int(seed))

    def _prepare(self, settings: Settings, seed: int) -> None:
        s = self.settings = settings
        self.seed = seed
        self.tiling = TILINGS[s.tiling]
        self.lattice = snapped_lattice(s)
        self.offset = lattice_offset(self.seed)
        self.cells = build_cells(self.tiling, self.lattice, self.offset, self.seed, s.jitter, self.device)
        self.footprint = (1.5 if s.window_shape == 0 else 1.0) * (0.4 if self.tiling.base.small_cells else 1.0)
        # what the cell distance gathers, one row per quantity: point x, y, then the border rooms
        self.lookup = torch.cat([self.cells.point, border_rooms(self.cells.point, self.cells.centre, self.cells.half)],
                                1).T.contiguous()
        self.angle0 = self.kernels = None
        if s.windowed and not shortcut(s.window_blend, 0.0):
            self.angle0 = start_angles(self.cells)
        if s.feature_mixture != 0:
            self.kernels = build_kernels(self.cells, s.jmin, s.jmax, s.winfeatcorrel, s.orientation, s.sigcos,
                                         s.sigcosvar, s.feature_aniso)
        self.shape = FeatureShape(s.feature_norm, s.frequency, s.thickness, s.curvature, self.footprint)
        width = CANDIDATE_BLOCKS * self.cells.grid.slots  # the windowed modes' kernels are sparse (fewer)
        if not s.windowed:
            width = max(width, NEAREST_POINTS * max(s.jmin, s.jmax, 1))
        budget = CHUNK_BUDGET.get(self.device.type, CHUNK_BUDGET["cpu"])
        self.chunk = max(256, budget // width)

    def grid(self, res: int) -> torch.Tensor:
        """The field at the pixel centres of a res × res image (row 0 on top)."""
        t = (torch.arange(res, dtype=torch.float32, device=self.device) + 0.5) / res
        y, x = torch.meshgrid(t, t, indexing="ij")
        return self.at_image(torch.stack([x.flatten(), y.flatten()], -1)).view(res, res)

    def at_image(self, u: torch.Tensor) -> torch.Tensor:
        """The field (P,) at image positions u (P, 2); the pattern has period 1 on both axes."""
        s = self.settings
        with one_cpu_thread(self.device):
            u = distort(u, s.distortion_amplitude, s.distortion_gain, s.distortion_frequency, s.zoom, self.seed)
            f32 = dict(dtype=torch.float32, device=self.device)
            lattice = torch.as_tensor(self.lattice.T, **f32)  # snapped: piecewise constant in these three
            for value in (s.zoom, s.aspect, s.rotation):
                lattice = constant_in(value, lattice)
            return self.at_lattice(u @ lattice + torch.as_tensor(self.offset, **f32))

    def at_lattice(self, x: torch.Tensor) -> torch.Tensor:
        """The field (P,) at lattice points x (P, 2) inside the image's parallelogram (± a block).

        The unwindowed modes take one pass per chunk (the `NEAREST_POINTS` nearest, then the
        kernels of every one). The windowed modes take two: the pairs a window can weight
        (`window_pairs`) of every chunk first, then the cell polygons of the cells that are some
        point's nearest (a fraction of the table), then the values.
        """
        with one_cpu_thread(self.device):
            chunks = [x[start:start + self.chunk] for start in range(0, len(x), self.chunk)]
            if not self.settings.windowed:
                return torch.cat([self._unwindowed_value(chunk, *self._nearest(chunk)) for chunk in chunks])
            pairs = [self.window_pairs(chunk) for chunk in chunks]
            vertices = None
            if self.angle0 is not None:
                vertices = self._polygons(torch.cat([found.nearest for found in pairs]))
            return torch.cat([self._windowed_value(chunk, found, vertices) for chunk, found in zip(chunks, pairs)])

    def _polygons(self, rows: torch.Tensor) -> torch.Tensor:
        """Polygon vertices (N, V, 2) of the cells at table `rows`; the other rows' are 0."""
        s = self.settings
        radii = border_radii(self.cells, self.tiling, self.angle0, s.window_arity, s.window_larp, s.window_norm,
                             torch.unique(rows))
        return polygon_vertices(self.angle0, radii)

    def _candidates(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Table blocks (P, 9) of x's 3×3 blocks, the cell distances (P, S) to their cells (S = 9·slots,
        block by block, as in `CellTable.neighbours`) and their distances in the window norm (P, S).

        The point and border rooms of every candidate come in one lookup of the (6, N) `lookup`
        table, one contiguous row per quantity, a block's slots at a time: a gather costs per
        index, and the arithmetic after it runs several times faster on contiguous rows than on
        interleaved columns.
        """
        s = self.settings
        blocks = self.cells.neighbour_blocks(x, self.tiling)
        quantities = 2 if shortcut(s.window_larp, 0.0) else 6  # larp 0: no border rooms needed
        per_block = self.lookup[:quantities].view(quantities, -1, self.cells.grid.slots)
        gathered = per_block.index_select(1, blocks.flatten()).view(quantities, len(x), -1)
        dx, dy = x[:, 0:1] - gathered[0], x[:, 1:2] - gathered[1]
        return blocks, *cell_distance(dx, dy, gathered[2:], s.window_larp, s.window_norm)

    def _rows(self, blocks: torch.Tensor, pixel: torch.Tensor, column: torch.Tensor) -> torch.Tensor:
        """Table rows of candidates `column` (any shape) of pixels `pixel` (broadcasting) among the
        candidates of `blocks` (P, 9) (`_candidates`)."""
        slots = self.cells.grid.slots
        block = torch.div(column, slots, rounding_mode="floor")
        return blocks.view(-1)[pixel * blocks.shape[1] + block] * slots + (column - block * slots)

    def _nearest(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The `NEAREST_POINTS` table rows nearest to x (P, 2) under the cell distance (P, K) and the
        cell distance to the nearest (P,): the unwindowed modes' kernels are those of every one."""
        blocks, dist, _ = self._candidates(x)
        near, order = dist.topk(min(NEAREST_POINTS, dist.shape[1]), dim=1, largest=False)
        # empty slots are FAR, so they carry no weight
        return self._rows(blocks, torch.arange(len(x), device=x.device)[:, None], order), near[:, 0]

    def window_pairs(self, x: torch.Tensor) -> WindowPairs:
        """The (pixel, point) pairs of x (P, 2) that a window can weight: among each pixel's
        `NEAREST_POINTS` nearest under the cell distance, the nearest (its cellular window) and
        those within the radial window's footprint (beyond it the radial window is 0).

        No sort: where the points within the footprint are all among the `NEAREST_POINTS` nearest
        (no more than that many cells are as near as the farthest of them), which holds for almost
        every pixel, they are the pairs; only the other pixels find their K-th nearest distance.
        Indices are int32 (all pairs of an image wait for the second pass).
        """
        blocks, dist, radius = self._candidates(x)
        near, first = dist.min(1)
        count = dist.shape[1]
        weighted = radius <= self.footprint
        weighted.view(-1)[first + count * torch.arange(len(x), device=x.device)] = True
        if count > NEAREST_POINTS:
            farthest = (dist * weighted).amax(1, keepdim=True)  # D ≥ 0; no `where`: several times slower
            crowded = torch.nonzero((dist <= farthest).sum(1) > NEAREST_POINTS)[:, 0]
            if len(crowded):
                kth = dist[crowded].topk(NEAREST_POINTS, dim=1, largest=False).values[:, -1:]
                weighted[crowded] &= dist[crowded] <= kth
        pair = torch.nonzero(weighted.view(-1))[:, 0]
        pixel = torch.div(pair, count, rounding_mode="floor")
        column = pair - pixel * count
        nearest = self._rows(blocks, torch.arange(len(x), device=x.device), first)
        return WindowPairs(nearest.to(torch.int32), near, pixel.to(torch.int32),
                           self._rows(blocks, pixel, column).to(torch.int32), radius.view(-1).index_select(0, pair),
                           column == first.index_select(0, pixel))

    def _window_weights(self, x: torch.Tensor, pairs: WindowPairs, vertices: torch.Tensor | None) -> torch.Tensor:
        """W (Q,) of every pair: the radial window of its point plus, for a pixel's nearest point,
        the cellular window (with the cell polygons' `vertices`)."""
        s = self.settings
        weight = (1.0 - s.window_blend) * radial_window(pairs.radius, s.window_shape, self.footprint)
        if vertices is not None:
            cv = cellular_window(x, pairs.nearest, self.cells.point, self.angle0, vertices, s.window_smoothness)
            cellular = s.window_blend * cellular_profile(cv, s.window_sigwcell)
            weight = weight + torch.where(pairs.first, cellular[pairs.pixel], torch.zeros_like(weight))
        return weight

    def _weighted_features(self, x: torch.Tensor, pixel: torch.Tensor, rows: torch.Tensor,
                           weight: torch.Tensor) -> torch.Tensor:
        """Σ_k W_k·F_k (P,) over the pairs (`pixel`, table `rows`) with a weight (those under
        `WEIGHT_FLOOR` are 0): kernels are evaluated for those pairs only."""
        s = self.settings
        keep = torch.nonzero(weight > 0)[:, 0]
        pixel, weight = pixel[keep], weight[keep]
        f = windowed_features(s.feature_mixture, x, pixel, rows[keep], self.kernels, self.shape, s.jmax, s.phase)
        return per_pixel(len(x), pixel, weight * f)

    def _windowed_value(self, x: torch.Tensor, pairs: WindowPairs, vertices: torch.Tensor | None) -> torch.Tensor:
        """The field (P,) at x of modes 0–2 from its window pairs (`window_pairs`)."""
        s = self.settings
        weight = self._window_weights(x, pairs, vertices)
        if s.feature_mixture == 0:
            value = per_pixel(len(x), pairs.pixel, weight)
        else:
            weight = floored(weight)
            value = self._weighted_features(x, pairs.pixel, pairs.row, weight)
        if s.window_shape == 0:
            value = value / per_pixel(len(x), pairs.pixel, weight).clamp(min=1e-12)
        return value.clamp(min=0.0) - TIE_BREAK * pairs.near

    def _unwindowed_value(self, x: torch.Tensor, kept: torch.Tensor, near: torch.Tensor) -> torch.Tensor:
        """The field (P,) at x of modes 3 and 4 from its nearest points and distance (`_nearest`)."""
        s = self.settings
        ff, envelope, r, sigma = kernel_terms(x, kept, self.kernels, self.shape)
        value = unwindowed_feature(s.feature_mixture, ff, envelope, r, sigma, self.kernels.gather("prior", kept),
                                   self.footprint, s.phase)
        return value.clamp(min=0.0) - TIE_BREAK * near
