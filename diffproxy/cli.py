"""The `diffproxy` command: one sub-command per module in `diffproxy.commands`.

Every user error (`DiffproxyError`) becomes a one-line message on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module
from typing import Sequence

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
    except DiffproxyError as e:
        print(f"diffproxy {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"diffproxy {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
