"""Parsing `--param name=value` options against a parameter space."""

from __future__ import annotations

from typing import Sequence

from ..errors import ParamError
from ..params import ParamSpace, Params


def parse_param_options(space: ParamSpace, items: Sequence[str] | None) -> Params:
    """Turn ["bricks_x=8", "gap=0.1"] into a validated, default-completed dict."""
    raw: dict[str, object] = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep:
            raise ParamError(f"--param expects name=value, got '{item}'")
        spec = space[name.strip()]
        text = text.strip()
        if spec.kind == "bool":
            if text.lower() not in ("true", "false", "1", "0"):
                raise ParamError(f"parameter '{spec.name}': expected true/false, got '{text}'")
            raw[spec.name] = text.lower() in ("true", "1")
        elif spec.kind == "choice" and text in spec.choices:
            raw[spec.name] = text
        else:
            try:
                value = float(text)
            except ValueError:
                raise ParamError(f"parameter '{spec.name}': '{text}' is not a number") from None
            raw[spec.name] = value
    return space.validate(raw)
