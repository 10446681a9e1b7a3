"""`--quiet` and `--json`, the same on every long-running command, for scripts and batch jobs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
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


def emit_run(args: argparse.Namespace, out_dir: Path, summary: dict[str, Any], line: str) -> None:
    """The end of a command that fills a run folder with a report: the summary with the folder's and
    the report's paths, or the info line and the report's path."""
    report = Path(out_dir) / "report.html"
    emit(args, {**summary, "out_dir": str(out_dir), "report": str(report)}, [line, f"report: {report}"])
