"""`diffproxy graphs`: list the example material graphs shipped with the package."""

from __future__ import annotations

import argparse
import json

from ..graph import example_graphs

NAME = "graphs"
HELP = "list the bundled example graphs (a name works wherever a graph path does)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")


def run(args: argparse.Namespace) -> int:
    examples = example_graphs()
    if args.json:
        print(json.dumps({e.name: {"title": e.title, "generators": list(e.generators), "description": e.description,
                                   "path": str(e.path)} for e in examples}, indent=2))
        return 0
    width = max(len(e.name) for e in examples)
    for e in examples:
        print(f"{e.name:<{width}}  {', '.join(e.generators):<16} {e.description}")
    return 0
