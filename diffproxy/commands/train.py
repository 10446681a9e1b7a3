"""`diffproxy train`: train a proxy for one generator into a run folder (resumable, torchrun-aware)."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import torch

from .. import generators
from ..errors import DiffproxyError
from ..proxy import Trainer, export, get_preset
from ..proxy.batches import open_batches
from ..proxy.config import NetworkConfig, TrainConfig
from ..proxy.presets import PRESETS
from ..proxy.run_dir import RunDirectory
from ..proxy.train import with_overrides
from ..validation import check_seed, check_time_budget
from .device_arg import add_device_argument
from .help_format import BACKBONE_WEIGHTS_HELP

NAME = "train"
HELP = "train a differentiable proxy of a generator (checkpoints, exact resume, CSV log, grids)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="generator name (see `diffproxy generators`)")
    p.add_argument("-o", "--output", required=True, metavar="RUN_DIR", help="run folder")
    p.add_argument("--preset", choices=tuple(PRESETS), help="network + recipe (default cpu; a resumed run keeps its own)")
    p.add_argument("--data", default="online", help="'online' (render on the fly) or a dataset folder")
    p.add_argument("--resume", action="store_true", help="continue the run in RUN_DIR (starts it if RUN_DIR is empty)")
    add_device_argument(p)
    p.add_argument("--steps", type=int, default=10000, help="train until this step (absolute, default 10000)")
    p.add_argument("--time-budget", type=float, metavar="S", help="stop after S seconds of this session (default: no limit)")
    p.add_argument("--batch", type=int, help="batch size per device (default: the preset's)")
    p.add_argument("--lr", type=float, help="Adam learning rate (default 0.0025)")
    p.add_argument("--perceptual-every", type=int, metavar="K",
                   help="feature/style terms every K-th step, 0 = L1 only (default: the preset's)")
    p.add_argument("--perceptual-res", type=int, metavar="R", help="resize to R before the perceptual terms (default: the preset's)")
    p.add_argument("--adversarial", action=argparse.BooleanOptionalAction, default=None,
                   help="conditional critic term (default: on for stochastic generators)")
    p.add_argument("--eval-every", type=int, default=500, metavar="N", help="held-out evaluation and grid every N steps")
    p.add_argument("--eval-n", type=int, help="held-out samples per evaluation (default: the preset's, 64)")
    p.add_argument("--ckpt-every", type=int, default=1000, metavar="N", help="checkpoint every N steps")
    p.add_argument("--log-every", type=int, default=10, metavar="N", help="CSV log row every N steps")
    p.add_argument("--init-from", metavar="CKPT", help="start from another proxy's weights (file, folder or name; default: a fresh initialisation)")
    p.add_argument("--seed", type=int, default=0, help="generator seed of the training images")
    p.add_argument("--sample-seed", type=int, default=0, help="parameter sampling (and shuffling) seed")
    p.add_argument("--init-seed", type=int, default=0, help="network initialisation seed")
    p.add_argument("--backbone", default="auto", help="perceptual backbone name (default auto)")
    p.add_argument("--backbone-weights", help=BACKBONE_WEIGHTS_HELP)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--export", action="store_true", help="copy the best weights to diffproxy/models/ at the end")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(max(1, args.threads))
    gen = generators.get(args.name)
    stored = RunDirectory(args.output).identity() if args.resume else None
    preset = get_preset(args.preset or (stored or {}).get("preset") or "cpu")
    base = preset.train
    if stored and stored.get("preset") == preset.name:  # a resumed run keeps its network and recipe
        preset = replace(preset, network=NetworkConfig.from_json(stored["network"]))
        base = TrainConfig.from_json(stored["train"])
    cfg = with_overrides(base, batch=args.batch, lr=args.lr, perceptual_every=args.perceptual_every,
                         perceptual_res=args.perceptual_res, eval_n=args.eval_n)
    for flag in ("seed", "sample_seed", "init_seed"):
        check_seed(getattr(args, flag), f"--{flag.replace('_', '-')}")
    if args.time_budget is not None:
        check_time_budget(args.time_budget, "--time-budget")
    for flag in ("steps", "eval_every", "ckpt_every", "log_every"):
        if getattr(args, flag) < 1:
            raise DiffproxyError(f"--{flag.replace('_', '-')} must be ≥ 1, got {getattr(args, flag)}")
    batches = open_batches(args.data, gen.name, preset.network.res, seed=args.seed, sample_seed=args.sample_seed)
    perceptual = None
    if cfg.perceptual_every > 0:
        from ..perceptual import PerceptualLoss, load_backbone

        perceptual = PerceptualLoss(load_backbone(args.backbone, args.backbone_weights, device=args.device))
    trainer = Trainer(args.output, batches, preset, train=cfg, perceptual=perceptual,
                      backbone=perceptual.backbone_name if perceptual is not None else None, device=args.device,
                      adversarial=args.adversarial, resume=args.resume, init_from=args.init_from,
                      init_seed=args.init_seed)
    with trainer:                          # holds the run folder's lock while it trains
        progress = trainer.train(args.steps, time_budget=args.time_budget, eval_every=args.eval_every,
                                 ckpt_every=args.ckpt_every, log_every=args.log_every, progress_bar=not args.quiet)
    if not trainer.ctx.is_main:
        return 0
    summary = {"run": args.output, "step": progress.step, "images_seen": progress.images_seen,
               "wall_s": round(progress.wall_s, 1), "best_l1": progress.best_l1, "last_eval": progress.last_eval}
    if args.export:
        summary["exported"] = str(export(args.output))
    print(json.dumps(summary, indent=2))
    return 0
