"""PPTBF, point process texture basis functions (Guehl et al. 2020), thresholded to a structure mask.

PPTBF(x) = Σ_k W_k(x)·F_k(x) over the feature points nearest to x: a window W blending the
cellular window of the cell holding x with radial windows of the nearby points, times a feature F,
a per-cell mixture of stringed Gabor kernels. The field is cut at its (1 − threshold) quantile, so
`threshold` is the foreground fraction of the mask (§6 of the generator notes).

Evaluation is in torch, per pixel, on CPU or CUDA: the 18 point-process tilings build a small
table of cells per image (`pptbf_cells`), each pixel gathers the cells of its 3×3 neighbouring
blocks, keeps the 18 nearest under the cell distance, and evaluates windows and kernels on them.

Resolution independence and tiling: `zoom` counts cells per image, and the lattice that zoom,
aspect and rotation describe is snapped to whole periods of the tiling (`pptbf_lattice`). Every
tiling therefore tiles on the torus at every parameter value; rotation moves in lattice steps
(about 1/zoom radians). Turbulence frequencies are whole noise cells per image for the same reason.

The rendered image is the mask with analytic anti-aliasing: pixels off the contour are exactly
0 or 1 and `image > 0.5` is the binary mask `field > cut` (see `pptbf_threshold`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from ..params import ParamSpace, ParamSpec, Params
from . import register
from .base import Generator, check_resolution
from .pptbf_cells import CellTable, build_cells, take
from .pptbf_distortion import distort
from .pptbf_feature import MIXTURES, FeatureShape, Kernels, build_kernels, cell_features, kernel_terms, \
    unwindowed_feature
from .pptbf_lattice import snap_lattice
from .pptbf_threshold import coverage_mask, display_remap, quantile_cut
from .pptbf_tilings import CANDIDATE_BLOCKS, TILINGS, TilingType
from .pptbf_window import (border_radii, blend_norm, cell_distance, cellular_profile, cellular_window,
                           radial_window, start_angles)

WINDOW_SHAPES = ("normalised_gaussian", "gaussian", "triangular", "rectangular")
NEAREST_POINTS = 18
WEIGHT_FLOOR = 1e-3  # window weights below this are dropped with their kernels
TIE_BREAK = 1e-3  # orders plateaus of equal field by distance to the nearest point, so quantiles are exact
# elements of the largest per-chunk tensor (pixels × points × kernels): cache-sized on CPU
CHUNK_BUDGET = {"cpu": 1 << 17, "cuda": 1 << 23}


def _spec(name, kind, low, high, default, artist_low=None, artist_high=None, doc="", **kw) -> ParamSpec:
    return ParamSpec(name, kind, low, high, default, artist_low=artist_low, artist_high=artist_high, doc=doc, **kw)


# Full ranges: the semiproctex GUI (Guehl) ranges, widened where published fitted files or the
# proxy table go beyond them. Artist ranges: the DiffPPTBF proxy table (`PPTBF_1_1`), with window
# shape 1 and mixture 1 held fixed; deviations are noted per parameter.
SPACE = ParamSpace((
    _spec("threshold", "float", 0.0, 1.0, 0.5, 0.1, 0.9,
          "foreground fraction of the mask (quantile threshold); artist range trimmed from [0, 1]"),
    _spec("tiling", "int", 0, len(TILINGS) - 1, 0, 0, len(TILINGS) - 1, "point-process tiling type (0–17)"),
    _spec("jitter", "float", 0.0, 1.0, 0.5, 0.01, 0.91, "feature point randomness in its cell"),
    _spec("zoom", "float", 1.0, 64.0, 6.0, 1.7, 12.8,
          "cells per image (the DiffPPTBF 20–150 px per cell at 256 px); snapped to whole periods"),
    _spec("rotation", "float", 0.0, 2.0, 0.0, 0.0, 0.125, "lattice rotation, × π rad (snapped to the lattice)"),
    _spec("aspect", "float", 0.01, 10.0, 1.0, 1.0, 3.0, "cell stretch along x"),
    _spec("distortion_amplitude", "float", 0.0, 0.25, 0.0, 0.0, 0.18, "turbulence amplitude, image widths"),
    _spec("distortion_gain", "float", 0.0, 4.0, 0.0, 0.0, 0.5, "turbulence gain per octave"),
    _spec("distortion_frequency", "float", 0.0, 4.0, 1.0, 1.0, 2.0, "turbulence frequency, × zoom"),
    _spec("window_shape", "choice", 0, 3, 1, 1, 1, "radial window shape (fixed per proxy)", choices=WINDOW_SHAPES),
    _spec("window_arity", "float", 2.0, 10.0, 6.0, 3.0, 10.0, "cell polygon of 2^round(arity) vertices"),
    _spec("window_larp", "float", 0.0, 1.0, 0.0, 0.0, 0.9, "Voronoi (0) to rectangular (1) cells"),
    _spec("window_norm", "float", 0.0, 3.0, 2.0, 1.0, 3.0, "window norm L_n (3 = L∞)"),
    _spec("window_smoothness", "float", 0.0, 2.0, 1.0, 0.0, 2.0, "cell border: linear, chamfered (1), rounded (2)"),
    _spec("window_blend", "float", 0.0, 1.0, 0.8, 0.6, 1.0, "cellular (1) versus radial (0) window"),
    _spec("window_sigwcell", "float", 0.01, 4.0, 0.6, 0.5, 0.7, "cellular window decay"),
    _spec("feature_mixture", "choice", 0, 4, 1, 1, 1, "feature mixture mode (fixed per proxy)", choices=MIXTURES),
    _spec("feature_norm", "float", 0.0, 3.0, 2.0, 2.0, 2.0, "kernel norm (fixed)"),
    _spec("winfeatcorrel", "float", 0.0, 1.0, 0.3, 0.0, 0.7, "kernel centres pulled to the feature point"),
    _spec("feature_aniso", "float", 0.0, 5.0, 1.0, 0.0, 5.0, "kernel squash along y, 2^aniso"),
    _spec("jmin", "int", 0, 16, 2, 1, 9, "fewest kernels per cell"),
    _spec("jmax", "int", 0, 16, 5, 1, 9, "most kernels per cell"),
    _spec("sigcos", "float", 0.0, 10.0, 1.5, 1.0, 2.0, "kernel envelope sharpness"),
    _spec("sigcosvar", "float", 0.0, 1.0, 0.2, 0.2, 0.2, "random variation of sigcos (fixed)"),
    _spec("frequency", "int", 0, 16, 2, 0, 8, "stripes per cell"),
    _spec("phase", "float", 0.0, 1.0, 0.0, 0.0, 0.0, "feature phase, × π/2 (1 inverts; fixed)"),
    _spec("thickness", "float", 0.001, 2.0, 0.5, 0.1, 1.0, "stripe thickness (profile exponent 1/τ)"),
    _spec("curvature", "float", 0.0, 1.0, 0.2, 0.0, 1.0, "0 straight stripes, 1 rings"),
    _spec("orientation", "float", 0.0, 0.5, 0.2, 0.0, 0.45, "random kernel rotation range, × π"),
))


@dataclass(frozen=True)
class Settings:
    """Validated parameters as typed fields (the evaluation's view of a parameter dict)."""

    threshold: float
    tiling: int
    jitter: float
    zoom: float
    rotation: float
    aspect: float
    distortion_amplitude: float
    distortion_gain: float
    distortion_frequency: float
    window_shape: int
    window_arity: float
    window_larp: float
    window_norm: float
    window_smoothness: float
    window_blend: float
    window_sigwcell: float
    feature_mixture: int
    feature_norm: float
    winfeatcorrel: float
    feature_aniso: float
    jmin: int
    jmax: int
    sigcos: float
    sigcosvar: float
    frequency: int
    phase: float
    thickness: float
    curvature: float
    orientation: float

    @classmethod
    def of(cls, params: Mapping[str, Any] | None) -> "Settings":
        return cls(**SPACE.validate(params))

    @property
    def windowed(self) -> bool:
        """Modes 0–2 weight features by the window; bombing (3) and max (4) ignore it."""
        return self.feature_mixture <= 2


def image_lattice(params: Mapping[str, Any] | None) -> np.ndarray:
    """The snapped image lattice M (2×2): lattice units per image along each image axis."""
    s = Settings.of(params)
    tiling = TILINGS[s.tiling]
    return snap_lattice(s.zoom, s.aspect, s.rotation, tiling.base.period, tiling.density)


def _pixel_positions(res: int, device: torch.device) -> torch.Tensor:
    """Pixel centres (res², 2) as (x, y) in [0, 1), row-major with row 0 on top."""
    t = (torch.arange(res, dtype=torch.float32, device=device) + 0.5) / res
    y, x = torch.meshgrid(t, t, indexing="ij")
    return torch.stack([x.flatten(), y.flatten()], -1)


@dataclass
class _Image:
    """Everything per image that the per-pixel evaluation gathers from."""

    s: Settings
    tiling: TilingType
    cells: CellTable
    footprint: float
    angle0: torch.Tensor | None
    radii: torch.Tensor | None
    kernels: Kernels | None
    shape: FeatureShape


def _prepare(s: Settings, seed: int, device: torch.device) -> tuple[_Image, np.ndarray]:
    tiling = TILINGS[s.tiling]
    m = snap_lattice(s.zoom, s.aspect, s.rotation, tiling.base.period, tiling.density)
    cells = build_cells(tiling, m, seed, s.jitter, device)
    footprint = (1.5 if s.window_shape == 0 else 1.0) * (0.4 if tiling.base.small_cells else 1.0)
    angle0 = radii = kernels = None
    if s.windowed and s.window_blend > 0:
        angle0 = start_angles(cells)
        radii = border_radii(cells, tiling, angle0, s.window_arity, s.window_larp, s.window_norm)
    if s.feature_mixture != 0:
        kernels = build_kernels(cells, s.jmin, s.jmax, s.winfeatcorrel, s.orientation, s.sigcos, s.sigcosvar,
                                s.feature_aniso)
    shape = FeatureShape(s.feature_norm, s.frequency, s.thickness, s.curvature, footprint)
    return _Image(s, tiling, cells, footprint, angle0, radii, kernels, shape), m


def _window_weights(x: torch.Tensor, kept: torch.Tensor, im: _Image) -> torch.Tensor:
    """W_k (P, K): the radial window of every kept point plus the cellular window of the nearest."""
    s, cells = im.s, im.cells
    rel = x[:, None] - take(cells.point, kept)
    radial = radial_window(blend_norm(rel[..., 0], rel[..., 1], s.window_norm), s.window_shape, im.footprint)
    weight = (1.0 - s.window_blend) * radial
    if im.radii is not None:
        first = kept[:, 0]
        cv = cellular_window(x, take(cells.point, first), take(im.angle0, first), take(im.radii, first),
                             s.window_smoothness)
        weight[:, 0] += s.window_blend * cellular_profile(cv, s.window_sigwcell)
    return weight


def _field_chunk(x: torch.Tensor, im: _Image) -> torch.Tensor:
    """The PPTBF field at lattice points x (P, 2)."""
    s, cells = im.s, im.cells
    rows = cells.neighbours(x, im.tiling)
    dist = cell_distance(x[:, None], take(cells.point, rows), take(cells.centre, rows), take(cells.half, rows),
                         s.window_larp, s.window_norm)
    near, order = dist.topk(min(NEAREST_POINTS, dist.shape[1]), dim=1, largest=False)
    kept = rows.gather(1, order)  # nearest first; empty slots are FAR, so they carry no weight
    if not s.windowed:
        ff, envelope, r, sigma = kernel_terms(x, kept, im.kernels, im.shape)
        value = unwindowed_feature(s.feature_mixture, ff, envelope, r, sigma, im.kernels.gather("prior", kept),
                                   im.footprint, s.phase)
    else:
        weight = _window_weights(x, kept, im)
        if s.feature_mixture == 0:
            value = weight.sum(1)
        else:
            weight = torch.where(weight < WEIGHT_FLOOR, torch.zeros_like(weight), weight)
            used = torch.nonzero((weight > 0).any(0))  # only points with weight here need kernels
            kept_w = kept[:, :int(used.max()) + 1 if len(used) else 1]
            ff, envelope, _, _ = kernel_terms(x, kept_w, im.kernels, im.shape)
            amplitude = im.kernels.gather("amplitude", kept_w) if s.feature_mixture == 1 else None
            f = cell_features(s.feature_mixture, ff, envelope, amplitude, s.jmax, s.phase)
            value = (weight[:, :kept_w.shape[1]] * f).sum(1)
        if s.window_shape == 0:
            value = value / weight.sum(1).clamp(min=1e-12)
    return value.clamp(min=0.0) - TIE_BREAK * near[:, 0]


def raw_field(params: Mapping[str, Any] | None, res: int, seed: int = 0, device: str | torch.device = "cpu"
              ) -> torch.Tensor:
    """The PPTBF field (res, res) before any normalisation; its (1 − threshold) quantile is the cut."""
    s = Settings.of(params)
    res = check_resolution(res)
    device = torch.device(device)
    im, m = _prepare(s, int(seed), device)
    u = distort(_pixel_positions(res, device), s.distortion_amplitude, s.distortion_gain,
                s.distortion_frequency, s.zoom, int(seed))
    x = u @ torch.as_tensor(m.T, dtype=torch.float32, device=device)
    kernels = max(s.jmin, s.jmax, 1) if s.feature_mixture else 1
    slots = CANDIDATE_BLOCKS * im.cells.grid.slots
    chunk = max(256, CHUNK_BUDGET.get(device.type, CHUNK_BUDGET["cpu"]) // max(NEAREST_POINTS * kernels, slots))
    out = torch.empty(res * res, device=device)
    for start in range(0, res * res, chunk):
        out[start:start + chunk] = _field_chunk(x[start:start + chunk], im)
    return out.view(res, res)


def pptbf_field(params: Mapping[str, Any] | None, res: int, seed: int = 0, device: str | torch.device = "cpu"
                ) -> torch.Tensor:
    """The continuous PPTBF (res, res) in [0, 1], remapped for display (min 0, mean ½, max 1).

    A soft target: the remap is monotonic, so thresholding it at its quantile gives the same mask.
    """
    return display_remap(raw_field(params, res, seed, device))


def pptbf_mask(params: Mapping[str, Any] | None, res: int, seed: int = 0, device: str | torch.device = "cpu",
               antialias: bool = True) -> torch.Tensor:
    """The structure mask (res, res): binary, or with anti-aliased contour pixels (`mask > 0.5` is binary)."""
    field = raw_field(params, res, seed, device)
    return coverage_mask(field, quantile_cut(field, Settings.of(params).threshold), antialias)


def pptbf_masks(params: Sequence[Mapping[str, Any]], res: int, seed: int = 0, device: str | torch.device = "cpu",
                antialias: bool = True) -> torch.Tensor:
    """Masks of many parameter sets (B, res, res) on `device`, each exactly as `pptbf_mask` makes it."""
    res = check_resolution(res)
    if not len(params):
        return torch.zeros(0, res, res, device=device)
    return torch.stack([pptbf_mask(p, res, seed, device, antialias) for p in params])


class PPTBFGenerator(Generator):
    """PPTBF structure masks; `device` picks where torch evaluates (CPU by default)."""

    name = "pptbf"
    space = SPACE
    stochastic = False
    description = "PPTBF (Guehl et al. 2020) structure mask: 18 tilings, cellular/radial windows, Gabor features"

    def __init__(self, device: str | torch.device = "cpu"):
        self.device = torch.device(device)

    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        return pptbf_mask(params, res, seed, self.device).cpu().numpy()

    def render_batch(self, params: Sequence[Mapping[str, Any]], res: int = 256, seed: int = 0) -> np.ndarray:
        masks = pptbf_masks([self.space.validate(p) for p in params], check_resolution(res), seed, self.device)
        return masks.clamp(0.0, 1.0).cpu().numpy().astype(np.float32)


register(PPTBFGenerator())
