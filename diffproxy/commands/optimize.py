"""`diffproxy optimize`: match a material graph to a target photo or SVBRDF folder."""

from __future__ import annotations

import argparse

NAME = "optimize"
HELP = "optimise a material graph's parameters to match a target (photo or SVBRDF map folder)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("graph", help="material graph JSON")
    p.add_argument("target", help="target photo (any size; centre-cropped and resized) or a folder of maps")
    p.add_argument("-o", "--output", required=True, help="run folder (checkpoints, results, report.html)")
    p.add_argument("--preset", default="fast", help="fast (default, minutes on a CPU), quick (64², for benchmarks) "
                   "or paper (the published schedule)")
    p.add_argument("--method", choices=("ours", "match", "cmaes", "grid"), default="ours")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--time-budget", type=float, default=None, help="seconds, for --method cmaes")
    p.add_argument("--no-polish", action="store_true",
                   help="ours without the polish between Stages II and III (the paper's stages alone)")
    p.add_argument("--resume", action="store_true", help="continue the run held in the output folder")
    p.add_argument("--force", action="store_true",
                   help="discard the run held in the output folder (only the files diffproxy wrote there)")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from ..optimize import get_preset, run as optimize

    preset = get_preset(args.preset)
    if args.no_polish:
        preset = dataclasses.replace(preset, polish_radius=0)
    result = optimize(args.graph, args.target, preset=preset, method=args.method, out_dir=args.output,
                      seed=args.seed, device=args.device, resume=args.resume, force=args.force,
                      time_budget=args.time_budget)
    print(f"{result.method}: feature {result.initial_loss['feature']:.4f} → {result.final_loss['feature']:.4f}, "
          f"style {result.initial_loss['style']:.4f} → {result.final_loss['style']:.4f} "
          f"in {result.seconds:.0f} s (backbone {result.backbone})")
    print(f"report: {result.out_dir / 'report.html'}")
    return 0
