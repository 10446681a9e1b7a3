"""The `diffproxy` command: one sub-command per module in `diffproxy.commands`.

Every user error becomes a one-line message on stderr and exit status 2, here and nowhere else:
a `DiffproxyError`, an `OSError` (disk full, permission denied), a decompression bomb and an input
nested too deeply to parse. Bad options (an unusable `--device` among them: its choices are the
devices this machine has, `validation.available_devices`) are refused by argparse before any work.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module
from typing import Sequence

from PIL import Image

from . import __version__
from .commands.help_format import DefaultsShownFormatter
from .errors import DiffproxyError

# Each module defines `NAME`, `HELP`, `add_arguments(parser)` and `run(args) -> int | None`.
COMMANDS = (
    "generators",
    "graphs",
    "sample",
    "render_generator",
    "dataset",
    "dataset_index",
    "train",
    "proxy_eval",
    "render",
    "optimize",
    "fit_mask",
    "demo",
    "batch",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="diffproxy", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for mod_name in COMMANDS:
        mod = import_module(f"diffproxy.commands.{mod_name}")
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP, formatter_class=DefaultsShownFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print(f"diffproxy {args.command}: interrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        print(f"diffproxy {args.command}: error: {user_message(e)}", file=sys.stderr)
        return 2


USER_ERRORS = (DiffproxyError, OSError, Image.DecompressionBombError, RecursionError)
"""What a user's input or environment can cause: printed as one line (exit 2), never a traceback."""


def user_message(error: BaseException) -> str:
    """One line for a user error: the message of ours; for the others, what failed and on which file."""
    if isinstance(error, DiffproxyError):
        text = str(error)
    elif isinstance(error, RecursionError):
        text = "an input is nested too deeply to read (e.g. a JSON document thousands of levels deep)"
    elif isinstance(error, Image.DecompressionBombError):
        text = f"an image is too large to decode safely ({error})"
    elif isinstance(error, OSError) and error.filename is not None:
        text = f"'{error.filename}': {error.strerror or error}"
    else:
        text = f"{type(error).__name__}: {error}"
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())
