"""`diffproxy proxy-eval`: fidelity and inversion figures of a trained proxy against its generator."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from ..errors import DiffproxyError
from ..images import atomic_write_bytes, save_png
from ..output_folder import open_folder
from ..proxy import evaluate_proxy, export, inversion_benchmark, load
from .device_arg import add_device_argument
from .help_format import BACKBONE_WEIGHTS_HELP

NAME = "proxy-eval"
HELP = "measure a proxy on held-out parameters: L1, SSIM, comparison grid, proxy inversion"
OUTPUT_FILES = ("grid.png", "eval.json")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("proxy", metavar="NAME_OR_PATH", help="shipped model name, weights file, checkpoint or run folder")
    p.add_argument("--n", type=int, default=256, help="held-out samples for L1/SSIM (default 256)")
    p.add_argument("--inversion", type=int, default=20, metavar="N", help="held-out targets to invert (0 = skip)")
    p.add_argument("--restarts", type=int, default=8, help="random restarts per inversion target")
    p.add_argument("--search", type=int, default=0, metavar="K",
                   help="init search: start the restarts from the best of K prior draws by proxy loss "
                   "(default 0: random starts)")
    p.add_argument("--oracle", action="store_true",
                   help="also scan the discrete parameters with the real generator (which targets are identifiable)")
    p.add_argument("--polish", action="store_true",
                   help="also report the counts after a real-generator scan of each from the inversion's result")
    p.add_argument("--inversion-steps", type=int, default=150, help="Adam steps per inversion")
    p.add_argument("--inversion-lr", type=float, default=0.03, help="Adam learning rate on normalised θ")
    p.add_argument("--backbone", default="auto", help="perceptual backbone for inversion (default auto)")
    p.add_argument("--backbone-weights", help=BACKBONE_WEIGHTS_HELP)
    p.add_argument("--l1-only", action="store_true", help="invert with L1 alone (no perceptual backbone)")
    add_device_argument(p)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("-o", "--output", metavar="DIR", help="write eval.json and grid.png here (default: nothing written)")
    p.add_argument("--export", action="store_true",
                   help="also ship the proxy to diffproxy/models/ with these figures in its model card")
    p.add_argument("--json", action="store_true", help="print JSON")


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(max(1, args.threads))
    if args.n < 1 or args.inversion < 0 or args.restarts < 1 or args.inversion_steps < 1 or args.search < 0:
        raise DiffproxyError("--n, --restarts and --inversion-steps must be ≥ 1, --inversion and --search ≥ 0")
    if args.output:                      # a folder that cannot take the results fails before the slow part
        with open_folder(args.output, NAME) as folder:
            folder.check_free(OUTPUT_FILES)
    proxy = load(args.proxy, device=args.device)
    figures, sheet = evaluate_proxy(proxy, n=args.n)
    report = {"proxy": str(args.proxy), "model": {k: proxy.card.get(k) for k in
                                                 ("generator", "preset", "res", "steps", "samples_seen", "device",
                                                  "backbone", "fingerprint")},
              "fidelity": figures}
    if args.inversion:
        perceptual = None
        if not args.l1_only:
            from ..perceptual import PerceptualLoss, load_backbone

            perceptual = PerceptualLoss(load_backbone(args.backbone, args.backbone_weights, device=args.device))
        report["inversion"] = inversion_benchmark(proxy, perceptual, n=args.inversion, restarts=args.restarts,
                                                  steps=args.inversion_steps, lr=args.inversion_lr,
                                                  search=args.search, oracle=args.oracle,
                                                  polish=args.polish)
    if args.output:
        with open_folder(args.output, NAME):
            save_png(Path(args.output) / "grid.png", sheet)
            atomic_write_bytes(Path(args.output) / "eval.json", (json.dumps(report, indent=2) + "\n").encode())
    if args.export:
        report["exported"] = str(export(args.proxy, card_updates={"evaluation": report}))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        f = figures
        iou = f", mask IoU {f['iou']:.4f}" if "iou" in f else ""
        print(f"{proxy.generator}: held-out L1 {f['l1']:.4f}, SSIM {f['ssim']:.4f}{iou} over {f['n']} samples")
        inv = report.get("inversion")
        if inv:
            print(f"inversion over {inv['n']} targets: discrete parameters exact {inv['discrete_exact_share']}, "
                  f"continuous mean |Δθ| {inv['continuous_mean_abs_error']}")
    return 0
