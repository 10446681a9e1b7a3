"""Colour nodes: uniform colour, HSL adjustment, gradient map, grayscale conversion, channel
combine and split."""

from __future__ import annotations

import torch
from torch import Tensor

from ..errors import ParamError
from ..params import ParamSpace
from .ramp import locate, ordered_positions, stack_params, step_specs
from .registry import FilterDef, choice_param, float_param, register
from .tensors import Scalar, as_color, luminance, per_sample, smoothstep, source_like

CHANNELS = ("rgb", "gray")
GRADIENT_ANCHORS = 4
INTERPOLATIONS = ("linear", "smooth")
HSL_EPS = 1e-8


def _output(rgb: Tensor, channels: str) -> Tensor:
    if channels not in CHANNELS:
        raise ParamError(f"channels '{channels}' is not one of {list(CHANNELS)}")
    return luminance(rgb) if channels == "gray" else rgb


def uniform_color(res: int, r: Scalar = 0.5, g: Scalar = 0.5, b: Scalar = 0.5, channels: str = "rgb",
                  dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> Tensor:
    """A constant image [B|1, 3|1, res, res]; gray output is the colour's luminance."""
    comps = torch.broadcast_tensors(*(torch.as_tensor(v, dtype=dtype, device=device) for v in (r, g, b)))
    rgb = torch.stack([c.reshape(-1) for c in comps], dim=1).clamp(0.0, 1.0)
    return _output(rgb[:, :, None, None].expand(-1, -1, res, res), channels)


def rgb_to_hsl(rgb: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """[B,3,H,W] → hue, saturation, lightness, each [B,1,H,W] in [0, 1]."""
    r, g, b = rgb[:, 0:1], rgb[:, 1:2], rgb[:, 2:3]
    hi, lo = rgb.max(dim=1, keepdim=True).values, rgb.min(dim=1, keepdim=True).values
    light = 0.5 * (hi + lo)
    chroma = hi - lo
    sat = chroma / (1.0 - (2.0 * light - 1.0).abs()).clamp_min(HSL_EPS)
    c = chroma.clamp_min(HSL_EPS)
    hue6 = torch.where(hi == r, torch.remainder((g - b) / c, 6.0),
                       torch.where(hi == g, (b - r) / c + 2.0, (r - g) / c + 4.0))
    return hue6 / 6.0, sat.clamp(0.0, 1.0), light


def hsl_to_rgb(hue: Tensor, sat: Tensor, light: Tensor) -> Tensor:
    """The inverse of `rgb_to_hsl` (hue taken modulo 1)."""
    a = sat * torch.minimum(light, 1.0 - light)
    n = torch.tensor([0.0, 8.0, 4.0], dtype=hue.dtype, device=hue.device).view(1, 3, 1, 1)
    k = torch.remainder(n + hue * 12.0, 12.0)
    return light - a * torch.clamp(torch.minimum(k - 3.0, 9.0 - k), -1.0, 1.0)


def hsl(img: Tensor, hue: Scalar = 0.5, saturation: Scalar = 0.5, lightness: Scalar = 0.5) -> Tensor:
    """Shift hue by hue·2 − 1 turns and add saturation·2 − 1 and lightness·2 − 1 (clamped); 0.5 is
    neutral for all three. Gray input is treated as colour."""
    h, s, l = rgb_to_hsl(as_color(img))
    h = h + 2.0 * per_sample(hue, img) - 1.0
    s = (s + 2.0 * per_sample(saturation, img) - 1.0).clamp(0.0, 1.0)
    l = (l + 2.0 * per_sample(lightness, img) - 1.0).clamp(0.0, 1.0)
    return hsl_to_rgb(h, s, l).clamp(0.0, 1.0)


def gradient_map(img: Tensor, steps: Tensor, colors: Tensor, interpolation: str = "linear",
                 channels: str = "rgb") -> Tensor:
    """Map gray values through a colour ramp of N anchors: positions from `steps` ([N] or [B, N]
    increments, kept ordered by `ramp.ordered_positions`), colours `colors` ([N, 3] or [B, N, 3]).
    Colours beyond the end anchors are held; `smooth` eases each segment with a smoothstep."""
    if interpolation not in INTERPOLATIONS:
        raise ParamError(f"gradient_map: interpolation '{interpolation}' is not one of {list(INTERPOLATIONS)}")
    gray = luminance(img)
    b, _, h, w = gray.shape
    pos = ordered_positions(torch.atleast_2d(steps).to(img))
    cols = (colors if colors.ndim == 3 else colors[None]).to(img)
    bb = max(b, pos.shape[0], cols.shape[0])
    k, t = locate(gray.expand(bb, 1, h, w).reshape(bb, -1), pos)
    if interpolation == "smooth":
        t = smoothstep(t)
    cols = cols.expand(bb, -1, -1)
    idx = k[:, :, None].expand(-1, -1, 3)
    rgb = torch.lerp(cols.gather(1, idx), cols.gather(1, idx + 1), t[:, :, None])
    return _output(rgb.transpose(1, 2).reshape(bb, 3, h, w).clamp(0.0, 1.0), channels)


def grayscale(img: Tensor, weight_r: Scalar = 1 / 3, weight_g: Scalar = 1 / 3, weight_b: Scalar = 1 / 3) -> Tensor:
    """Weighted sum of the channels, clamped to [0, 1]; gray input passes through."""
    if img.shape[1] == 1:
        return img
    w = (per_sample(weight_r, img), per_sample(weight_g, img), per_sample(weight_b, img))
    return (img[:, 0:1] * w[0] + img[:, 1:2] * w[1] + img[:, 2:3] * w[2]).clamp(0.0, 1.0)


def channel_combine(red: Tensor, green: Tensor, blue: Tensor) -> Tensor:
    """Three gray images (colour ones are converted by luminance) → one colour image."""
    return torch.cat(torch.broadcast_tensors(luminance(red), luminance(green), luminance(blue)), dim=1)


def channel_split(img: Tensor, channel: str = "r") -> Tensor:
    """One channel of a colour image as gray; gray input passes through."""
    if channel not in "rgb" or len(channel) != 1:
        raise ParamError(f"channel_split: channel '{channel}' is not one of ['r', 'g', 'b']")
    i = "rgb".index(channel)
    return img if img.shape[1] == 1 else img[:, i:i + 1]


def _colour_specs(prefixes: tuple[str, ...], defaults: tuple[float, ...]) -> tuple:
    return tuple(float_param(p, 0.0, 1.0, d) for p, d in zip(prefixes, defaults))


def _ramp_colours(p: dict) -> Tensor:
    rgb = [stack_params(p, c, GRADIENT_ANCHORS) for c in "rgb"]
    return torch.stack(torch.broadcast_tensors(*rgb), dim=-1)


register(FilterDef(
    name="uniform_color", inputs=(), optional=(),
    space=ParamSpace(_colour_specs(("r", "g", "b"), (0.5, 0.5, 0.5)) + (
        choice_param("channels", CHANNELS, "rgb", doc="gray outputs the colour's luminance"),)),
    fn=lambda x, p, res: uniform_color(res, p["r"], p["g"], p["b"], CHANNELS[p["channels"]],
                                       **source_like(p, ("r",))),
    doc="a constant colour or gray",
))

register(FilterDef(
    name="hsl", inputs=("input",), optional=(),
    space=ParamSpace(_colour_specs(("hue", "saturation", "lightness"), (0.5, 0.5, 0.5))),
    fn=lambda x, p, res: hsl(x["input"], p["hue"], p["saturation"], p["lightness"]),
    doc="hue / saturation / lightness shift; 0.5 is neutral",
))

register(FilterDef(
    name="gradient_map", inputs=("input",), optional=(),
    space=ParamSpace(step_specs(GRADIENT_ANCHORS) + tuple(
        float_param(f"{c}_{i}", 0.0, 1.0, i / (GRADIENT_ANCHORS - 1), doc=f"{c} of anchor {i}")
        for i in range(GRADIENT_ANCHORS) for c in "rgb") + (
        choice_param("interpolation", INTERPOLATIONS, "linear"),
        choice_param("channels", CHANNELS, "rgb", doc="gray outputs the ramp's luminance"),
    )),
    fn=lambda x, p, res: gradient_map(x["input"], stack_params(p, "step", GRADIENT_ANCHORS), _ramp_colours(p),
                                      INTERPOLATIONS[p["interpolation"]], CHANNELS[p["channels"]]),
    doc=f"colour ramp with {GRADIENT_ANCHORS} ordered anchors (black to white by default)",
))

register(FilterDef(
    name="grayscale", inputs=("input",), optional=(),
    space=ParamSpace(_colour_specs(("weight_r", "weight_g", "weight_b"), (1 / 3, 1 / 3, 1 / 3))),
    fn=lambda x, p, res: grayscale(x["input"], p["weight_r"], p["weight_g"], p["weight_b"]),
    doc="weighted channel sum",
))

register(FilterDef(
    name="channel_combine", inputs=("red", "green", "blue"), optional=(), space=ParamSpace(()),
    fn=lambda x, p, res: channel_combine(x["red"], x["green"], x["blue"]),
    doc="three gray images into one colour image",
))

register(FilterDef(
    name="channel_split", inputs=("input",), optional=(),
    space=ParamSpace((choice_param("channel", ("r", "g", "b"), "r"),)),
    fn=lambda x, p, res: channel_split(x["input"], "rgb"[p["channel"]]),
    doc="one channel of a colour image",
))
