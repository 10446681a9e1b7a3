"""The `--device` option: its choices are the torch devices this machine actually has."""

from __future__ import annotations

import argparse

from ..validation import available_devices


def add_device_argument(p: argparse.ArgumentParser, what: str = "torch device") -> None:
    """`--device`, refused at parse time unless it is one of `validation.available_devices()`."""
    p.add_argument("--device", default="cpu", choices=available_devices(), help=what)
