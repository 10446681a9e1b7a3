"""Tone mapping of values: levels, curve, histogram scan, soft threshold, invert.

All act per channel on gray or colour images and keep the channel count.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..params import ParamSpace
from .ramp import locate, ordered_positions, stack_params, step_specs
from .registry import FilterDef, float_param, register
from .tensors import Scalar, per_sample, safe_pow, smoothstep

MIN_WIDTH = 1e-4
# The mid-tone slider spans exponents 1/9 … 9 (Substance's range), mapped smoothly.
GAMMA_RANGE = 9.0
CURVE_ANCHORS = 4


def levels(img: Tensor, in_low: Scalar = 0.0, in_mid: Scalar = 0.5, in_high: Scalar = 1.0,
           out_low: Scalar = 0.0, out_high: Scalar = 1.0) -> Tensor:
    """Substance-style levels: normalise [in_low, in_high] to [0, 1] (inverting when in_low >
    in_high), apply the mid-tone gamma, then map to [out_low, out_high].

    The exponent is 9^(2·in_mid − 1): 1 at mid 0.5, brightening below it, darkening above. It spans
    DiffMat's 1/9 … 9 but is smooth at 0.5, where DiffMat's |2·mid − 1| has a kink with zero
    gradient, which would pin an optimiser starting from the default.
    """
    lo, hi = per_sample(in_low, img), per_sample(in_high, img)
    flip = lo > hi
    x = torch.where(flip, 1.0 - img, img)
    lo, hi = torch.where(flip, 1.0 - lo, lo), torch.where(flip, 1.0 - hi, hi)
    x = ((x - lo) / (hi - lo).clamp_min(MIN_WIDTH)).clamp(0.0, 1.0)
    x = safe_pow(x, GAMMA_RANGE ** (2.0 * per_sample(in_mid, img) - 1.0))
    return torch.lerp(per_sample(out_low, img), per_sample(out_high, img), x).clamp(0.0, 1.0)


def curve(img: Tensor, steps: Tensor, values: Tensor) -> Tensor:
    """A smooth tone curve through N anchors: positions from `steps` ([N] or [B, N] increments, see
    `ramp.ordered_positions`), outputs `values` ([N] or [B, N]). Cubic Hermite between anchors with
    Catmull-Rom tangents (C¹, differentiable in every anchor); values beyond the end anchors are
    held; the result is clamped to [0, 1]."""
    b, c, h, w = img.shape
    steps, values = torch.atleast_2d(steps).to(img), torch.atleast_2d(values).to(img)
    pos = ordered_positions(steps)
    bb = max(b, pos.shape[0], values.shape[0])
    pos, values = pos.expand(bb, -1), values.expand(bb, -1)
    # Catmull-Rom slopes: secants between neighbours, one-sided at the ends.
    gap = (pos[:, 1:] - pos[:, :-1]).clamp_min(MIN_WIDTH)
    secant = (values[:, 1:] - values[:, :-1]) / gap
    slope = torch.cat([secant[:, :1], 0.5 * (secant[:, 1:] + secant[:, :-1]), secant[:, -1:]], dim=1)
    x = img.expand(bb, c, h, w).reshape(bb, -1)
    k, t = locate(x, pos)
    y0, y1 = values.gather(1, k), values.gather(1, k + 1)
    m0, m1, d = slope.gather(1, k), slope.gather(1, k + 1), gap.gather(1, k)
    t2, t3 = t * t, t * t * t
    y = (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * d * m0 + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * d * m1
    return y.reshape(bb, c, h, w).clamp(0.0, 1.0)


def histogram_scan(img: Tensor, position: Scalar = 0.5, contrast: Scalar = 0.0) -> Tensor:
    """Slide a ramp of width 1 − contrast across the histogram: position 0 gives black, 1 white, and
    (0.5, contrast 0) the identity; contrast 1 is a hard threshold."""
    width = (1.0 - per_sample(contrast, img)).clamp_min(MIN_WIDTH)
    low = (1.0 - per_sample(position, img)) * (1.0 + width) - width
    return ((img - low) / width).clamp(0.0, 1.0)


def soft_threshold(img: Tensor, threshold: Scalar = 0.5, softness: Scalar = 0.1) -> Tensor:
    """A smoothstep of width `softness` centred on `threshold`: a binarisation that keeps gradients."""
    width = per_sample(softness, img).clamp_min(MIN_WIDTH)
    return smoothstep((img - per_sample(threshold, img)) / width + 0.5)


def invert(img: Tensor) -> Tensor:
    return 1.0 - img


register(FilterDef(
    name="levels", inputs=("input",), optional=(),
    space=ParamSpace((
        float_param("in_low", 0.0, 1.0, 0.0), float_param("in_mid", 0.0, 1.0, 0.5),
        float_param("in_high", 0.0, 1.0, 1.0), float_param("out_low", 0.0, 1.0, 0.0),
        float_param("out_high", 0.0, 1.0, 1.0),
    )),
    fn=lambda x, p, res: levels(x["input"], p["in_low"], p["in_mid"], p["in_high"], p["out_low"], p["out_high"]),
    doc="input range, mid-tone gamma and output range, per channel",
))

register(FilterDef(
    name="curve", inputs=("input",), optional=(),
    space=ParamSpace(step_specs(CURVE_ANCHORS) + tuple(
        float_param(f"value_{i}", 0.0, 1.0, i / (CURVE_ANCHORS - 1), doc=f"output at anchor {i}")
        for i in range(CURVE_ANCHORS))),
    fn=lambda x, p, res: curve(x["input"], stack_params(p, "step", CURVE_ANCHORS), stack_params(p, "value", CURVE_ANCHORS)),
    doc=f"smooth tone curve through {CURVE_ANCHORS} ordered anchors (identity by default)",
))

register(FilterDef(
    name="histogram_scan", inputs=("input",), optional=(),
    space=ParamSpace((float_param("position", 0.0, 1.0, 0.5), float_param("contrast", 0.0, 1.0, 0.0))),
    fn=lambda x, p, res: histogram_scan(x["input"], p["position"], p["contrast"]),
    doc="slide and sharpen a ramp over the value range",
))

register(FilterDef(
    name="soft_threshold", inputs=("input",), optional=(),
    space=ParamSpace((float_param("threshold", 0.0, 1.0, 0.5), float_param("softness", 0.0, 1.0, 0.1))),
    fn=lambda x, p, res: soft_threshold(x["input"], p["threshold"], p["softness"]),
    doc="smooth binarisation around a threshold",
))

register(FilterDef(
    name="invert", inputs=("input",), optional=(), space=ParamSpace(()),
    fn=lambda x, p, res: invert(x["input"]), doc="1 − input",
))
