"""One PPTBF pattern, prepared for evaluation at any point: cell table, cell polygons, kernels.

PPTBF(x) = Σ_k W_k(x)·F_k(x) over the `NEAREST_POINTS` feature points nearest to x under the cell
distance. The cell table (`cells`) holds every cell the image can reach; a point gathers the
cells of its 3×3 neighbouring blocks, sorts them, and evaluates the windows (`window`) and
kernels (`feature`) of the nearest, the kernels only where a window weights them. Points are
processed in chunks sized to the device, in two passes (`PPTBFPattern.at_lattice`).
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import numpy as np
import torch

from .cells import build_cells, take
from .distortion import distort
from .feature import FeatureShape, build_kernels, cell_features, kernel_terms, unwindowed_feature
from .lattice import lattice_offset, snap_lattice
from .scalars import constant_in, plain, shortcut
from .space import Settings
from .tilings import CANDIDATE_BLOCKS, TILINGS
from .window import (border_radii, border_room, cell_distance, cellular_profile, cellular_window,
                     polygon_vertices, radial_window, start_angles)

NEAREST_POINTS = 18
WEIGHT_FLOOR = 1e-3  # window weights below this are dropped with their kernels (see `floored`)
TIE_BREAK = 1e-3  # orders plateaus of equal field by distance to the nearest point, so the cut falls between pixels
# elements of the widest per-chunk tensor (pixels × candidate cells, or × points × kernels): on CPU
# large enough that per-operation costs are small, small enough to stay in cache
CHUNK_BUDGET = {"cpu": 1 << 18, "cuda": 1 << 23}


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
        self.ahead, self.behind = border_room(self.cells.point, self.cells.centre, self.cells.half)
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

        Two passes over the chunks: the nearest points of every point first, then the cell polygons
        of the cells that are some point's nearest (a fraction of the table), then the values.
        """
        with one_cpu_thread(self.device):
            chunks = [x[start:start + self.chunk] for start in range(0, len(x), self.chunk)]
            nearest = [self._nearest(chunk) for chunk in chunks]
            vertices = None
            if self.angle0 is not None:
                vertices = self._polygons(torch.cat([kept[:, 0] for kept, _, _ in nearest]))
            return torch.cat([self._value(chunk, *found, vertices) for chunk, found in zip(chunks, nearest)])

    def _polygons(self, rows: torch.Tensor) -> torch.Tensor:
        """Polygon vertices (N, V, 2) of the cells at table `rows`; the other rows' are 0."""
        s = self.settings
        radii = border_radii(self.cells, self.tiling, self.angle0, s.window_arity, s.window_larp, s.window_norm,
                             torch.unique(rows))
        return polygon_vertices(self.angle0, radii)

    def _nearest(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The `NEAREST_POINTS` table rows nearest to x (P, 2) under the cell distance, nearest first
        (P, K; int32, as they wait for the second pass), the cell distance to the nearest (P,) and
        the distances in the window norm (P, K)."""
        s, cells = self.settings, self.cells
        rows = cells.neighbours(x, self.tiling)
        diff = x[:, None] - take(cells.point, rows)
        dist, radius = cell_distance(diff, take(self.ahead, rows), take(self.behind, rows), s.window_larp,
                                     s.window_norm)
        near, order = dist.topk(min(NEAREST_POINTS, dist.shape[1]), dim=1, largest=False)
        # empty slots are FAR, so they carry no weight
        return rows.gather(1, order).to(torch.int32), near[:, 0], radius.gather(1, order)

    def _window_weights(self, x: torch.Tensor, kept: torch.Tensor, radius: torch.Tensor,
                        vertices: torch.Tensor | None) -> torch.Tensor:
        """W_k (P, K): the radial window of every kept point (at distances `radius`, (P, K)) plus the
        cellular window of the nearest (with the cell polygons' `vertices`)."""
        s = self.settings
        weight = (1.0 - s.window_blend) * radial_window(radius, s.window_shape, self.footprint)
        if vertices is not None:
            cv = cellular_window(x, kept[:, 0], self.cells.point, self.angle0, vertices, s.window_smoothness)
            weight[:, 0] += s.window_blend * cellular_profile(cv, s.window_sigwcell)
        return weight

    def _weighted_features(self, x: torch.Tensor, kept: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """Σ_k W_k·F_k (P,) over the (pixel, point) pairs with a weight (those under `WEIGHT_FLOOR` are 0).

        Kernels are evaluated for those pairs only (4.65 of a pixel's 18 points on average over the
        artist prior at 256²), not for every point of every pixel.
        """
        s = self.settings
        pixel, column = torch.nonzero(weight > 0, as_tuple=True)
        rows = kept[pixel, column][:, None]
        ff, envelope, _, _ = kernel_terms(x[pixel], rows, self.kernels, self.shape)
        amplitude = self.kernels.gather("amplitude", rows) if s.feature_mixture == 1 else None
        f = cell_features(s.feature_mixture, ff, envelope, amplitude, s.jmax, s.phase)[:, 0]
        return torch.zeros(len(x), dtype=f.dtype, device=x.device).index_add(0, pixel, weight[pixel, column] * f)

    def _value(self, x: torch.Tensor, kept: torch.Tensor, near: torch.Tensor, radius: torch.Tensor,
               vertices: torch.Tensor | None) -> torch.Tensor:
        """The field (P,) at x from its nearest points and distances (`_nearest`)."""
        s = self.settings
        if not s.windowed:
            ff, envelope, r, sigma = kernel_terms(x, kept, self.kernels, self.shape)
            value = unwindowed_feature(s.feature_mixture, ff, envelope, r, sigma, self.kernels.gather("prior", kept),
                                       self.footprint, s.phase)
        else:
            weight = self._window_weights(x, kept, radius, vertices)
            if s.feature_mixture == 0:
                value = weight.sum(1)
            else:
                weight = floored(weight)
                value = self._weighted_features(x, kept, weight)
            if s.window_shape == 0:
                value = value / weight.sum(1).clamp(min=1e-12)
        return value.clamp(min=0.0) - TIE_BREAK * near
