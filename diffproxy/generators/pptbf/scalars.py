"""Continuous PPTBF settings as Python floats (the numpy render) or 0-d tensors (the exact torch one).

The evaluation is written once for both. A branch that skips work at a special value (norm 2,
larp 0, smoothness 0, …) is a shortcut of the general formula, so it is taken only where the value
needs no gradient: at a parameter being differentiated the general formula runs and its
derivative is the one the image has.
"""

from __future__ import annotations

import math

import torch

Scalar = float | torch.Tensor


def shortcut(x: Scalar, value: float) -> bool:
    """Whether `x` equals `value` and needs no gradient, so a branch special to `value` may run."""
    if isinstance(x, torch.Tensor):
        return not x.requires_grad and float(x) == value
    return x == value


def plain(x: Scalar) -> float:
    """The value as a Python float, for what depends on it piecewise-constantly (snapping, rounding)."""
    return float(x.detach()) if isinstance(x, torch.Tensor) else float(x)


def expm1(x: Scalar) -> Scalar:
    return torch.expm1(x) if isinstance(x, torch.Tensor) else math.expm1(x)


def cos(x: Scalar) -> Scalar:
    return torch.cos(x) if isinstance(x, torch.Tensor) else math.cos(x)


def linear_in(x: Scalar, at: torch.Tensor, slope: torch.Tensor) -> torch.Tensor:
    """`at` (computed at the value of x) plus the first-order term in x, which is 0 in value.

    For a quantity linear in x this is exact, and gives it x's gradient without recomputing it
    from tensors (so the numpy render's numbers stay as they are).
    """
    if isinstance(x, torch.Tensor) and x.requires_grad:
        return at + (x - x.detach()) * slope
    return at


def constant_in(x: Scalar, at: torch.Tensor) -> torch.Tensor:
    """`at`, which depends on x only through a rounding (piecewise constant), with x's derivative
    there, 0, attached: an optimiser sees a zero gradient rather than a missing one."""
    if isinstance(x, torch.Tensor) and x.requires_grad:
        return at + 0.0 * x
    return at
