"""`diffproxy optimize`: match a material graph to a target photo or SVBRDF folder."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import DiffproxyError
from ..graph import AUTO
from ..optimize import PRESETS
from ..optimize.methods import DEFAULT_METHOD, METHODS
from .colour_weight_arg import add_colour_weight_argument, with_colour_weight
from .device_arg import add_device_argument
from .output_options import add_output_options, emit, emit_run
from .render import add_normal_convention

if TYPE_CHECKING:
    from ..optimize import OptimizeResult

NAME = "optimize"
HELP = "optimise a material graph's parameters to match a target (photo or SVBRDF map folder)"
METHOD_HELP = "; ".join(f"{m.name}: {m.description}" for m in METHODS.values())


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("graph", help="material graph JSON, a bundled example's name (see `diffproxy graphs`), or "
                   "'auto': rank the candidates (--graphs) by Stage I plus the init search, then optimise the best")
    p.add_argument("target", help="target photo (any size; centre-cropped and resized) or a folder of maps")
    p.add_argument("-o", "--output", required=True, help="run folder (checkpoints, results, report.html)")
    p.add_argument("--preset", choices=tuple(PRESETS), default="fast",
                   help="fast: minutes on a CPU; quick: 64², for benchmarks; paper: the published schedule")
    p.add_argument("--method", choices=tuple(METHODS), default=DEFAULT_METHOD, help=METHOD_HELP)
    p.add_argument("--seed", type=int, default=0, help="seed of the init search and CMA-ES")
    add_device_argument(p)
    p.add_argument("--time-budget", type=float, default=None,
                   help="seconds, for --method cmaes (default: the preset's cmaes_seconds)")
    p.add_argument("--graphs", nargs="+", default=None, metavar="GRAPH",
                   help="with graph 'auto': the candidates (default: every bundled example)")
    p.add_argument("--top", type=int, default=1, help="with graph 'auto': how many of the best-ranked graphs to optimise")
    p.add_argument("--no-polish", action="store_true",
                   help="leave out the real-generator polish between Stages II and III")
    add_colour_weight_argument(p)
    add_normal_convention(p)
    p.add_argument("--resume", action="store_true", help="continue the run held in the output folder")
    p.add_argument("--force", action="store_true",
                   help="discard the run held in the output folder (only the files diffproxy wrote there)")
    add_output_options(p)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from ..optimize import get_preset, run as optimize

    preset = with_colour_weight(get_preset(args.preset), args.colour_weight)
    if args.no_polish:
        preset = dataclasses.replace(preset, polish_radius=0)
    if args.graph == AUTO:
        return _run_auto(args, preset)
    if args.graphs is not None:
        raise DiffproxyError("--graphs applies to graph 'auto' only")
    result = optimize(args.graph, args.target, preset=preset, method=args.method, out_dir=args.output,
                      seed=args.seed, device=args.device, resume=args.resume, force=args.force,
                      time_budget=args.time_budget, progress=not args.quiet,
                      normal_convention=args.normal_convention)
    report_result(args, result)
    return 0


def _run_auto(args: argparse.Namespace, preset) -> int:
    from ..graph import example_names
    from ..optimize.graph_choice import optimize_auto

    ranking, results = optimize_auto(args.target, args.output, args.graphs or example_names(), args.top, preset,
                                     args.method, args.seed, args.device, args.resume, args.force, not args.quiet,
                                     args.time_budget, normal_convention=args.normal_convention)
    lines = [f"{i:2d}. {score.name}: {score.loss:.4f} (feature {score.feature:.4f}, style {score.style:.4f})"
             for i, score in enumerate(ranking, 1)]
    lines += [f"{r.method} on {r.graph.name}: feature {r.final_loss['feature']:.4f}, style {r.final_loss['style']:.4f}, "
              f"report: {Path(r.out_dir) / 'report.html'}" for r in results]
    emit(args, {"ranking": [s.to_json() for s in ranking],
                "runs": [{**r.to_json(), "out_dir": str(r.out_dir)} for r in results]}, lines)
    return 0


def report_result(args: argparse.Namespace, result: "OptimizeResult") -> None:
    """How an optimising command ends: the run's summary (`--json`), its info lines, or nothing."""
    emit_run(args, result.out_dir, result.to_json(),
             f"{result.method}: feature {result.initial_loss['feature']:.4f} → {result.final_loss['feature']:.4f}, "
             f"style {result.initial_loss['style']:.4f} → {result.final_loss['style']:.4f} "
             f"in {result.seconds:.0f} s (backbone {result.backbone})")
