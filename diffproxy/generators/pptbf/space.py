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

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from ...errors import ParamError
from ...params import ParamSpace, ParamSpec, Params
from .feature import MIXTURES
from .scalars import Scalar
from .tilings import TILINGS

WINDOW_SHAPES = ("normalised_gaussian", "gaussian", "triangular", "rectangular")
# continuous parameters that act through a rounding (the snapped lattice, whole noise cells, the
# polygon's 2^round(arity) vertices): the image is piecewise constant in them, their gradient is 0
STEPWISE = ("zoom", "aspect", "rotation", "distortion_frequency", "window_arity")
SEMIPROCTEX_WIDTH = 400  # the image width that the `resolution` (pixels per cell) of semiproctex files refers to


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
    """Validated parameters as typed fields (the evaluation's view of a parameter dict).

    Continuous fields are floats, or 0-d tensors in the exact torch version (`scalars`).
    """

    threshold: Scalar
    tiling: int
    jitter: Scalar
    zoom: Scalar
    rotation: Scalar
    aspect: Scalar
    distortion_amplitude: Scalar
    distortion_gain: Scalar
    distortion_frequency: Scalar
    window_shape: int
    window_arity: Scalar
    window_larp: Scalar
    window_norm: Scalar
    window_smoothness: Scalar
    window_blend: Scalar
    window_sigwcell: Scalar
    feature_mixture: int
    feature_norm: Scalar
    winfeatcorrel: Scalar
    feature_aniso: Scalar
    jmin: int
    jmax: int
    sigcos: Scalar
    sigcosvar: Scalar
    frequency: int
    phase: Scalar
    thickness: Scalar
    curvature: Scalar
    orientation: Scalar

    @classmethod
    def of(cls, params: Mapping[str, Any] | None) -> "Settings":
        return cls(**SPACE.validate(params))

    @property
    def windowed(self) -> bool:
        """Modes 0–2 weight features by the window; bombing (3) and max (4) ignore it."""
        return self.feature_mixture <= 2

# Structures fitted to real textures, from the semiproctex matching database (§6.6 of the notes):
# threshold, then the 28 values in table order. Realistic mask-fitting targets.
SEMIPROCTEX_EXAMPLES: dict[str, tuple[float, tuple[float, ...]]] = {
    name: (threshold, tuple(float(v) for v in values.split()))
    for name, threshold, values in (
        ("bricks", 0.716, "8 0.735 92 0 2.727 0.005 0.692 1.538 1 5.487 0.786 2 0.564 1 0.7 2 2 0 5 5 8 0.171 0.2 1 "
                          "0 0.419 0 0"),
        ("stones", 0.618, "0 0.855 67 0 1.082 0.019 0.831 0.676 1 3.352 0 2 2 1 0.7 1 2 1 5 2 3 2.254 0.324 0 0 "
                          "1.091 0 0.390"),
        ("animal_skin", 0.382, "6 1 20 0.444 0.936 0.015 0.469 0.796 1 2.615 0 2 2 1 0.7 2 2 0 5 3 9 0.256 0.128 1 "
                               "0 0.846 0 0.009"),
        ("metal_scratches", 0.121, "5 1 26 0.158 2.113 0.011 0 2.982 0 5.719 0 2 0 0 0.5 1 2 0 5 0 12 10 1 2 1 "
                                   "0.089 0.789 0.351"),
        ("cracked_asphalt", 0.737, "6 0 49 0.974 1.632 0.019 0.581 4 1 3.846 0.128 2 2 1 0.7 0 2 0.53 0 0 0 1 0.2 "
                                   "0 0 0.113 0 0.492"),
    )
}


def from_semiproctex(threshold: float, values: Sequence[float]) -> Params:
    """The parameters of a semiproctex structure file: its threshold, then its 28 values in table order.

    The file's resolution R (pixels per cell unit at `SEMIPROCTEX_WIDTH`) becomes the zoom that gives
    the same blocks per image; the other values carry over unchanged and are validated.
    """
    names = SPACE.names[1:]
    if len(values) != len(names):
        raise ParamError(f"a semiproctex structure has {len(names)} values after the threshold, got {len(values)}")
    params: dict[str, Any] = {"threshold": float(threshold)}
    for spec, value in zip(SPACE.specs[1:], values):
        params[spec.name] = int(round(value)) if spec.kind in ("int", "choice") else float(value)
    resolution = params["zoom"]
    if resolution <= 0:
        raise ParamError(f"parameter 'zoom': semiproctex resolution must be positive, got {resolution}")
    params["zoom"] = SEMIPROCTEX_WIDTH / resolution * math.sqrt(TILINGS[params["tiling"]].density)
    return SPACE.validate(params)
