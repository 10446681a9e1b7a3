"""The filter-node contract (`FilterDef`) and the registry every family module adds its nodes to.

A node is a pure torch function plus a declaration: its input slots, its parameters as a
`ParamSpace` in raw units, and an adapter `fn(inputs, params, res)` that the graph evaluator calls.
Float parameters reach `fn` as tensors (shape [] or [B], differentiable); int, bool and choice
parameters as Python values (choices as indices into their names).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import torch
from torch import Tensor

from ..errors import GraphError
from ..params import ParamSpace, ParamSpec
from ..registry import Registry

FilterFn = Callable[[dict[str, Tensor], dict[str, Any], int], Tensor]

SEED_MAX = 2**31 - 1


@dataclass(frozen=True)
class FilterDef:
    """One node type: `name` is the node "type" in graph JSON."""

    name: str
    inputs: tuple[str, ...]
    optional: tuple[str, ...]
    space: ParamSpace
    fn: FilterFn
    optimizable: bool = True
    doc: str = ""

    def __post_init__(self) -> None:
        slots = self.inputs + self.optional
        if len(set(slots)) != len(slots):
            raise ValueError(f"filter '{self.name}': input slots {slots} are not unique")

    @property
    def float_params(self) -> list[str]:
        """Names of the parameters an optimiser can move (the float ones)."""
        return [s.name for s in self.space if s.kind == "float"]

    def __call__(self, inputs: Mapping[str, Tensor] | None = None, params: Mapping[str, Any] | None = None,
                 res: int = 256) -> Tensor:
        """Run the node directly: checks the slots, completes `params` with defaults, and converts
        float values to tensors (of the inputs' dtype and device) so `fn` sees what the evaluator
        gives it. Tensors passed as float parameters are kept, so gradients reach them."""
        inputs = dict(inputs or {})
        for slot in self.inputs:
            if slot not in inputs:
                raise GraphError(f"filter '{self.name}': missing input '{slot}'")
        for slot in inputs:
            if slot not in self.inputs + self.optional:
                known = ", ".join(self.inputs + self.optional) or "none"
                raise GraphError(f"filter '{self.name}': unknown input '{slot}' (inputs: {known})")
        for slot, img in inputs.items():
            if not isinstance(img, Tensor) or img.ndim != 4 or img.shape[1] not in (1, 3):
                shape = tuple(img.shape) if isinstance(img, Tensor) else type(img).__name__
                raise GraphError(f"filter '{self.name}': input '{slot}' must be a [B, 1|3, H, W] tensor, got {shape}")
        like = next(iter(inputs.values()), None)
        dtype = like.dtype if like is not None else torch.get_default_dtype()
        device = like.device if like is not None else None
        return self.fn(inputs, self.complete_params(params, dtype, device), res)

    def complete_params(self, params: Mapping[str, Any] | None, dtype: torch.dtype = torch.float32,
                        device: torch.device | str | None = None) -> dict[str, Any]:
        """`params` validated and completed with defaults, float values as tensors."""
        params = dict(params or {})
        plain = {k: v for k, v in params.items() if not isinstance(v, Tensor)}
        for k, v in params.items():
            if isinstance(v, Tensor) and self.space[k].kind != "float":
                raise GraphError(f"filter '{self.name}': parameter '{k}' is a {self.space[k].kind}, not a tensor")
        out: dict[str, Any] = {**self.space.validate(plain), **{k: v for k, v in params.items() if k not in plain}}
        for s in self.space:
            if s.kind == "float" and not isinstance(out[s.name], Tensor):
                out[s.name] = torch.tensor(float(out[s.name]), dtype=dtype, device=device)
        return out


REGISTRY: Registry[FilterDef] = Registry("diffproxy.filters", [str(Path(__file__).parent)], "filter", GraphError)


def register(fdef: FilterDef) -> FilterDef:
    """Add a node type (called by each family module at import)."""
    return REGISTRY.register(fdef.name, fdef)


# -- parameter declaration shorthands (keyword names as in ParamSpec) --------------------------------

def float_param(name: str, low: float, high: float, default: float, artist: tuple[float, float] | None = None,
                doc: str = "") -> ParamSpec:
    """A continuous parameter; `artist` is the sub-range an optimiser normalises over."""
    lo, hi = artist if artist is not None else (low, high)
    return ParamSpec(name, "float", low, high, default, artist_low=lo, artist_high=hi, doc=doc)


def int_param(name: str, low: int, high: int, default: int, doc: str = "") -> ParamSpec:
    return ParamSpec(name, "int", low, high, default, doc=doc)


def choice_param(name: str, choices: tuple[str, ...], default: str, doc: str = "") -> ParamSpec:
    return ParamSpec(name, "choice", 0, 0, default, choices=choices, doc=doc)


def seed_param() -> ParamSpec:
    return ParamSpec("seed", "int", 0, SEED_MAX, 0, doc="random seed of the noise")
