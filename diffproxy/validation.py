"""User-given seeds, time budgets and devices, checked the same way by every command and entry point.

Why: a seed is hashed modulo 2⁶⁴, so −1 would silently mean 2⁶⁴−1 and 2⁶⁴ mean 0; a negative or
NaN budget would end a search before it starts and still report success.
"""

from __future__ import annotations

import math
from typing import Any

from typing import TYPE_CHECKING

import numpy as np

from .errors import ParamError

if TYPE_CHECKING:
    import torch

SEED_LIMIT = 1 << 63


def check_seed(seed: Any, what: str = "seed") -> int:
    """`seed` as an int in [0, 2⁶³), or a `ParamError` naming `what`."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParamError(f"{what} must be an integer, got {seed!r}")
    if not 0 <= int(seed) < SEED_LIMIT:
        raise ParamError(f"{what} must be in [0, 2^63), got {seed}")
    return int(seed)


def check_time_budget(seconds: Any, what: str = "time budget") -> float:
    """`seconds` as a positive finite float, or a `ParamError` naming `what`."""
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float, np.integer, np.floating)):
        raise ParamError(f"{what} must be a number of seconds, got {seconds!r}")
    if not (math.isfinite(seconds) and seconds > 0):
        raise ParamError(f"{what} must be a positive, finite number of seconds, got {seconds}")
    return float(seconds)


def check_device(name: Any) -> "torch.device":
    """`name` as a usable torch device, or a `ParamError` (unknown name, or CUDA absent here)."""
    import torch   # here, so that generator worker processes never import torch

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise ParamError(f"unknown device '{name}' (use cpu, or cuda where a GPU is present)") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ParamError(f"device '{name}' was asked for, but CUDA is not available here")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ParamError(f"device '{name}' does not exist: {torch.cuda.device_count()} CUDA device(s) here")
    if device.type not in ("cpu", "cuda"):
        raise ParamError(f"device '{name}' is not supported (use cpu or cuda)")
    return device
