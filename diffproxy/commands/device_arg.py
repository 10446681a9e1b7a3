"""The `--device` option: its choices are the torch devices this machine actually has."""

from __future__ import annotations

import argparse
from typing import Iterator

from ..validation import available_devices


class DeviceChoices:
    """`validation.available_devices()`, probed (CUDA and the other backends asked) only when
    argparse checks a `--device` given on the command line or prints the choices: building the
    parser of every sub-command, as each `diffproxy` call does, asks no device."""

    def __contains__(self, name: object) -> bool:
        return name in available_devices()

    def __iter__(self) -> Iterator[str]:
        return iter(available_devices())


def add_device_argument(p: argparse.ArgumentParser, what: str = "torch device") -> None:
    """`--device`, refused at parse time unless it is one of `validation.available_devices()`.
    The metavar keeps argparse from listing the choices (and so probing) while the parser is built."""
    p.add_argument("--device", default="cpu", choices=DeviceChoices(), metavar="DEVICE",
                   help=f"{what}: one of %(choices)s")
