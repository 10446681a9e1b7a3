"""Shared by the filter tests: one or more gradcheck cases per node, and the checks run on them.

A case gives parameter values and, per input slot, a value range and channel count, chosen away
from the node's kinks (clamps, ties, integer sample positions) so finite differences are valid.
`tileable=False` marks a case whose parameters do not commute with a roll (e.g. a rotation);
`on_kink` names parameters that sit on a kink in this case (checked by another case of the node).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from diffproxy import filters


@dataclass(frozen=True)
class Case:
    node: str
    params: dict[str, Any] = field(default_factory=dict)
    inputs: dict[str, tuple[float, float, int]] = field(default_factory=dict)  # slot → (low, high, channels)
    res: int = 8
    tileable: bool = True
    on_kink: tuple[str, ...] = ()

    @property
    def id(self) -> str:
        tag = ",".join(f"{k}={v}" for k, v in self.params.items() if isinstance(v, str))
        return f"{self.node}[{tag}]" if tag else self.node


GRAY, RGB = 1, 3
ANY = (0.05, 0.95, RGB)

_BLEND_RANGES = {
    "add": {"foreground": (0.05, 0.45, GRAY), "background": (0.05, 0.45, RGB)},
    "subtract": {"foreground": (0.05, 0.45, RGB), "background": (0.55, 0.9, RGB)},
    "divide": {"foreground": (0.55, 0.9, RGB), "background": (0.05, 0.45, RGB)},
    "add_sub": {"foreground": (0.35, 0.6, RGB), "background": (0.35, 0.65, RGB)},
}

CASES: list[Case] = [
    *[Case("blend", {"mode": m, "opacity": 0.7},
           {**_BLEND_RANGES.get(m, {"foreground": (0.05, 0.95, GRAY), "background": ANY}), "mask": (0.1, 0.9, GRAY)})
      for m in ("copy", "add", "subtract", "multiply", "add_sub", "max", "min", "switch", "divide", "overlay",
                "screen", "soft_light")],
    Case("levels", {"in_low": 0.1, "in_mid": 0.4, "in_high": 0.9, "out_low": 0.05, "out_high": 0.95},
         {"input": (0.15, 0.85, RGB)}),
    Case("levels", {"in_low": 0.9, "in_mid": 0.6, "in_high": 0.1, "out_low": 0.1, "out_high": 0.8},
         {"input": (0.15, 0.85, GRAY)}),
    Case("curve", {"step_0": 0.1, "step_1": 0.3, "step_2": 0.3, "step_3": 0.2,
                   "value_0": 0.1, "value_1": 0.4, "value_2": 0.5, "value_3": 0.9}, {"input": (0.12, 0.88, RGB)}),
    Case("curve", {"step_0": 0.2, "step_1": 0.5, "step_2": 0.4, "step_3": 0.3,
                   "value_0": 0.2, "value_1": 0.3, "value_2": 0.7, "value_3": 0.8}, {"input": (0.05, 0.95, GRAY)}),
    Case("histogram_scan", {"position": 0.45, "contrast": 0.3}, {"input": (0.25, 0.9, GRAY)}),
    Case("soft_threshold", {"threshold": 0.5, "softness": 0.6}, {"input": (0.22, 0.78, GRAY)}),
    Case("invert", {}, {"input": ANY}),
    Case("uniform_color", {"r": 0.3, "g": 0.6, "b": 0.8}),
    Case("uniform_color", {"r": 0.3, "g": 0.6, "b": 0.8, "channels": "gray"}),
    Case("hsl", {"hue": 0.45, "saturation": 0.55, "lightness": 0.48}, {"input": (0.15, 0.85, RGB)}),
    Case("gradient_map", {"step_0": 0.05, "step_1": 0.3, "step_2": 0.35, "step_3": 0.2,
                          **{f"{c}_{i}": 0.1 + 0.07 * i + 0.2 * "rgb".index(c) for i in range(4) for c in "rgb"}},
         {"input": (0.0, 1.0, GRAY)}),
    Case("gradient_map", {"step_0": 0.1, "step_1": 0.5, "step_2": 0.4, "step_3": 0.4, "interpolation": "smooth",
                          "channels": "gray", **{f"{c}_{i}": 0.9 - 0.2 * i for i in range(4) for c in "rgb"}},
         {"input": (0.0, 1.0, RGB)}),
    Case("grayscale", {"weight_r": 0.3, "weight_g": 0.5, "weight_b": 0.2}, {"input": ANY}),
    Case("channel_combine", {}, {"red": (0.0, 1.0, GRAY), "green": (0.0, 1.0, GRAY), "blue": (0.0, 1.0, RGB)}),
    Case("channel_split", {"channel": "g"}, {"input": ANY}),
    Case("blur", {"intensity": 40.0}, {"input": ANY}),
    Case("blur", {"intensity": 20.0}, {"input": (0.0, 1.0, GRAY)}, res=16),
    Case("sharpen", {"intensity": 0.5}, {"input": (0.3, 0.7, RGB)}),
    Case("warp", {"intensity": 2.0}, {"input": ANY, "gradient": (0.0, 1.0, GRAY)}),
    Case("directional_warp", {"intensity": 20.0, "angle": 0.1}, {"input": ANY, "displacement": (0.0, 1.0, GRAY)}),
    Case("transform_2d", {"offset_x": 0.1, "offset_y": 0.05, "rotation": 0.07, "scale_x": 1.3, "scale_y": 0.8},
         {"input": ANY}, tileable=False),
    Case("transform_2d", {"offset_x": 0.13, "offset_y": 0.31}, {"input": (0.0, 1.0, GRAY)},
         on_kink=("scale_x", "scale_y")),  # scale 1: where the shrink prefilter starts
    Case("normal", {"intensity": 1.5, "convention": "directx"}, {"input": (0.0, 1.0, GRAY)}),
    Case("normal", {"intensity": 3.0, "convention": "opengl"}, {"input": (0.0, 1.0, GRAY)}),
    Case("emboss", {"intensity": 2.0, "light_angle": 0.3}, {"input": (0.3, 0.7, RGB), "height": (0.0, 1.0, GRAY)}),
    Case("ambient_occlusion", {"radius": 40.0, "intensity": 1.5}, {"input": (0.0, 1.0, GRAY)}),
    Case("clouds", {"scale": 2, "octaves": 3, "roughness": 0.6}),
    Case("cells", {"scale": 3, "jitter": 0.7}),
    Case("cells", {"scale": 3, "jitter": 0.7, "mode": "edges"}, res=16),
]


def cases_for(*nodes: str) -> list[Case]:
    return [c for c in CASES if c.node in nodes]


def make_inputs(case: Case, dtype: torch.dtype = torch.float64, res: int | None = None, batch: int = 1,
                seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    res = res or case.res
    return {slot: lo + (hi - lo) * torch.rand(batch, ch, res, res, generator=g, dtype=dtype)
            for slot, (lo, hi, ch) in case.inputs.items()}


def run_gradcheck(case: Case) -> None:
    """gradcheck in float64 over every input image and every float parameter of the node."""
    fdef = filters.get(case.node)
    inputs = make_inputs(case)
    full = fdef.complete_params(case.params, torch.float64)
    names = [n for n in fdef.float_params if n not in case.on_kink]
    tensors = [v.requires_grad_() for v in inputs.values()] + [full[n].detach().clone().requires_grad_() for n in names]
    assert tensors, f"{case.id}: nothing to differentiate"

    def f(*ts):
        imgs = dict(zip(inputs, ts[:len(inputs)]))
        params = {**full, **dict(zip(names, ts[len(inputs):]))}
        return fdef(imgs, params, case.res)

    assert torch.autograd.gradcheck(f, tuple(tensors), eps=1e-6, atol=1e-5, rtol=1e-3)


def check_roll_commutes(case: Case, shift: tuple[int, int] = (3, 5)) -> None:
    """Tileability: filtering a circularly rolled input gives the rolled output."""
    fdef = filters.get(case.node)
    inputs = make_inputs(case, torch.float32, res=16, seed=1)
    out = fdef(inputs, case.params, 16)
    rolled = fdef({k: torch.roll(v, shift, dims=(-2, -1)) for k, v in inputs.items()}, case.params, 16)
    torch.testing.assert_close(rolled, torch.roll(out, shift, dims=(-2, -1)), atol=2e-5, rtol=1e-4)
