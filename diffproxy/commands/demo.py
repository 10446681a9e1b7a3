"""`diffproxy demo`: the main job on bundled data — a red-brick graph fitted to a CC0 brick photo
with the shipped proxies, in minutes on 2 CPU cores."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import DiffproxyError
from ..optimize.methods import METHODS

NAME = "demo"
HELP = "fit the bundled brick graph to the bundled brick photo (preset fast) and print the report's path"

ASSETS = Path(__file__).resolve().parent.parent / "assets"
GRAPHS = Path(__file__).resolve().parent.parent.parent / "graphs"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default="out/demo", help="run folder (default out/demo)")
    p.add_argument("--method", choices=tuple(METHODS), default="ours", help="see docs/RESULTS.md")
    p.add_argument("--device", default="cpu")


def run(args: argparse.Namespace) -> int:
    from ..optimize import run as optimize

    graph = GRAPHS / "red_brick.json"
    if not graph.is_file():
        raise DiffproxyError(f"bundled graph '{graph}' not found: run the demo from a source checkout")
    result = optimize(graph, ASSETS / "brick_photo.png", preset="fast", method=args.method,
                      out_dir=args.output, device=args.device, force=True)
    print(f"demo ({result.method}): feature {result.initial_loss['feature']:.4f} → {result.final_loss['feature']:.4f}, "
          f"style {result.initial_loss['style']:.4f} → {result.final_loss['style']:.4f} in {result.seconds:.0f} s")
    print(f"report: {Path(args.output) / 'report.html'}")
    return 0
