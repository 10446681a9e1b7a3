"""`--quiet` and `--json`, the same on every long-running command, for scripts and batch jobs."""

from __future__ import annotations

import argparse
import json
from typing import Any, Sequence


def add_output_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar and no info lines (errors and warnings still go to stderr)")
    p.add_argument("--json", action="store_true",
                   help="print a machine-readable summary on stdout at the end, instead of the info lines")


def emit(args: argparse.Namespace, summary: dict[str, Any], lines: Sequence[str]) -> None:
    """The command's last word: the JSON summary, the info lines, or (quiet) nothing."""
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    elif not args.quiet:
        for line in lines:
            print(line)
