"""`diffproxy fit-mask`: fit PPTBF parameters to a binary mask image."""

from __future__ import annotations

import argparse
import sys

from ..maskfit import METHODS
from .device_arg import add_device_argument
from .output_options import add_output_options, emit_run

NAME = "fit-mask"
HELP = ("fit PPTBF parameters to a binary mask (through the proxy, CMA-ES / Powell on the real PPTBF, "
        "or gradients through the exact PPTBF)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mask", help="mask image, white = foreground (gray/RGB/RGBA, 8/16-bit; thresholded at 0.5)")
    p.add_argument("-o", "--output", required=True, help="folder for params.json, mask.png, report.html, …")
    p.add_argument("--method", choices=tuple(METHODS), default="proxy",
                   help="proxy: the paper's proxy search; cmaes, powell: on the real PPTBF; exact: a prior screen "
                   "and discrete sweeps scored at 32², then Adam through the exact differentiable PPTBF")
    p.add_argument("--time-budget", type=float, metavar="S", help="seconds for the search (default 120)")
    p.add_argument("--seed", type=int, default=0, help="search seed (init samples, CMA-ES)")
    p.add_argument("--render-seed", type=int, default=0, help="PPTBF generator seed of the fitted mask")
    p.add_argument("--max-res", type=int, metavar="R",
                   help="working-resolution cap; larger masks are area-averaged down (default 256)")
    p.add_argument("--proxy", metavar="NAME_OR_PATH", help="proxy for --method proxy (default: the shipped pptbf)")
    p.add_argument("--backbone", default="auto", help="perceptual backbone (default auto)")
    add_device_argument(p, "proxy and loss device (the PPTBF renders on the CPU)")
    p.add_argument("--resume", action="store_true", help="continue the fit held in the output folder")
    p.add_argument("--force", action="store_true",
                   help="discard the fit held in the output folder (only the files diffproxy wrote there)")
    add_output_options(p)


def run(args: argparse.Namespace) -> int:
    from ..maskfit import DEFAULT_BUDGET, fit_mask, load_mask
    from ..maskfit.target import DEFAULT_MAX_RES

    # a bad mask fails before anything slow (backbone, proxy) is built
    target = load_mask(args.mask, DEFAULT_MAX_RES if args.max_res is None else args.max_res)
    budget = DEFAULT_BUDGET if args.time_budget is None else args.time_budget
    try:
        result = fit_mask(target, out_dir=args.output, method=args.method, time_budget=budget, seed=args.seed,
                          proxy=args.proxy, render_seed=args.render_seed, backbone=args.backbone,
                          resume=args.resume, force=args.force, device=args.device, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"progress saved in '{args.output}' (with the outputs of the best result so far, if any); "
              f"continue with --resume", file=sys.stderr)
        raise
    emit_run(args, result.out_dir, result.to_json(),
             f"{result.method}: loss {result.loss:.4f}, IoU {result.iou:.3f}, coverage error "
             f"{result.coverage_error:.3f} after {result.seconds:.0f} s, {result.evaluations} real evaluations "
             f"({result.stopped}; backbone {result.backbone})")
    return 0
