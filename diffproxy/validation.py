"""User-given seeds, time budgets and devices, checked the same way by every command and entry point.

Why: a seed is hashed modulo 2⁶⁴, so −1 would silently mean 2⁶⁴−1 and 2⁶⁴ mean 0; a negative or
NaN budget would end a search before it starts and still report success.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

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


def available_devices() -> tuple[str, ...]:
    """"cpu", and with CUDA "cuda" plus each "cuda:N": the devices `check_device` accepts, and the
    choices of every command's `--device` (so the CLI refuses anything else at parse time)."""
    import torch   # lazily: this module sits below every layer and is imported by light tools too

    if not torch.cuda.is_available():
        return ("cpu",)
    return ("cpu", "cuda", *(f"cuda:{i}" for i in range(torch.cuda.device_count())))


def check_device(name: Any) -> "torch.device":
    """`name` as a usable torch device (one of `available_devices()`), or a `ParamError` saying why not
    (unknown name, CUDA absent here, no such CUDA device, a device type the project does not run on)."""
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise ParamError(f"unknown device '{name}' (use {' or '.join(available_devices())})") from None
    if device.type not in ("cpu", "cuda"):
        raise ParamError(f"device '{name}' is not supported (use cpu or cuda)")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ParamError(f"device '{name}' was asked for, but CUDA is not available here")
    if str(device) not in available_devices():
        raise ParamError(f"device '{name}' does not exist: {torch.cuda.device_count()} CUDA device(s) here")
    return device
