"""The PPTBF parameter space and its typed view.

Full ranges: the semiproctex GUI (Guehl) ranges, widened where published fitted files or the proxy
table go beyond them. Artist (proxy) ranges: the DiffPPTBF proxy table (`PPTBF_1_1`) with window
shape 1 and mixture 1 held fixed, so there is one proxy per (shape, mixture). Deviations: the
threshold is trimmed to [0.1, 0.9] (near-empty masks teach a proxy nothing), zoom counts cells
across the image instead of pixels per cell, and the artist prior of zoom, turbulence and stripe
frequency is a truncated normal weighted towards moderate values (heavy turbulence and fine
stripes at high zoom fold into sub-pixel detail).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from ..params import ParamSpace, ParamSpec
from .pptbf_feature import MIXTURES
from .pptbf_tilings import TILINGS

WINDOW_SHAPES = ("normalised_gaussian", "gaussian", "triangular", "rectangular")


def _spec(name, kind, low, high, default, artist_low=None, artist_high=None, doc="", **kw) -> ParamSpec:
    return ParamSpec(name, kind, low, high, default, artist_low=artist_low, artist_high=artist_high, doc=doc, **kw)


SPACE = ParamSpace((
    _spec("threshold", "float", 0.0, 1.0, 0.5, 0.1, 0.9,
          "foreground fraction of the mask (quantile threshold); artist range trimmed from [0, 1]"),
    _spec("tiling", "int", 0, len(TILINGS) - 1, 0, 0, len(TILINGS) - 1, "point-process tiling type (0–17)"),
    _spec("jitter", "float", 0.0, 1.0, 0.5, 0.01, 0.91, "feature point randomness in its cell"),
    _spec("zoom", "float", 1.0, 64.0, 6.0, 1.7, 12.8, mean=6.0, std=3.5, doc=
          "cells across the image (DiffPPTBF: 20–150 px per cell at 256 px); snapped to whole periods"),
    _spec("rotation", "float", 0.0, 2.0, 0.0, 0.0, 0.125, "lattice rotation, × π rad (snapped to the lattice)"),
    _spec("aspect", "float", 0.01, 10.0, 1.0, 1.0, 3.0, "cell stretch along x"),
    _spec("distortion_amplitude", "float", 0.0, 0.25, 0.0, 0.0, 0.18, "turbulence amplitude, image widths",
          mean=0.02, std=0.04),
    _spec("distortion_gain", "float", 0.0, 4.0, 0.0, 0.0, 0.5, "turbulence gain per octave", mean=0.2, std=0.2),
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
    _spec("frequency", "int", 0, 16, 2, 0, 8, "stripes per cell", mean=2.0, std=2.0),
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
