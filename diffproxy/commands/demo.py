"""`diffproxy demo`: the main job on bundled data — a red-brick graph fitted to a CC0 brick photo
with the shipped proxies, in minutes on 2 CPU cores."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..optimize.methods import DEFAULT_METHOD, METHODS
from .colour_weight_arg import add_colour_weight_argument, with_colour_weight
from .device_arg import add_device_argument
from .optimize import METHOD_HELP, report_result
from .output_options import add_output_options

NAME = "demo"
HELP = "fit the bundled brick graph to the bundled brick photo (preset fast) and print the report's path"

DEMO_PHOTO = Path(__file__).resolve().parent.parent / "assets" / "brick_photo.png"
DEMO_GRAPH = "red_brick"   # a bundled example (diffproxy.graph.examples)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default="out/demo", help="run folder (default out/demo)")
    p.add_argument("--method", choices=tuple(METHODS), default=DEFAULT_METHOD, help=METHOD_HELP)
    add_colour_weight_argument(p)
    add_device_argument(p)
    add_output_options(p)


def run(args: argparse.Namespace) -> int:
    from ..optimize import get_preset, run as optimize

    preset = with_colour_weight(get_preset("fast"), args.colour_weight)
    result = optimize(DEMO_GRAPH, DEMO_PHOTO, preset=preset, method=args.method,
                      out_dir=args.output, device=args.device, force=True, progress=not args.quiet)
    report_result(args, result)
    return 0
