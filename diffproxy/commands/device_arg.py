"""The `--device` option: its choices are the torch devices this machine actually has."""

from __future__ import annotations

import argparse

import torch


def available_devices() -> tuple[str, ...]:
    """"cpu", and with CUDA "cuda" plus each "cuda:N"; asking for anything else fails at parse time."""
    if not torch.cuda.is_available():
        return ("cpu",)
    return ("cpu", "cuda", *(f"cuda:{i}" for i in range(torch.cuda.device_count())))


def add_device_argument(p: argparse.ArgumentParser, what: str = "torch device") -> None:
    p.add_argument("--device", default="cpu", choices=available_devices(), help=what)
