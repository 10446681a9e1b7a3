"""Side-by-side of proxy architectures at an equal CPU budget: which one should the `cpu` preset be?

Each variant trains on one generator (default brick, 64², online data) for the same number of
*process CPU seconds* on one torch thread (CPU time, not wall time, so that other work sharing the
cores does not bias the comparison), and is evaluated on held-out artist-space parameters every
`--eval-every` CPU seconds (evaluation time is not charged to the budget). Prints JSON and writes
it to `--out`.

    python benchmarks/proxy_presets.py --cpu-budget 360 --out docs/proxy_presets.json
    python benchmarks/proxy_presets.py --variants fourier,sg2-small --out /tmp/a.json   # a subset
    python benchmarks/proxy_presets.py --merge /tmp/a.json /tmp/b.json --out docs/proxy_presets.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

from diffproxy.proxy import Trainer
from diffproxy.proxy.batches import OnlineBatches
from diffproxy.proxy.config import NetworkConfig, TrainConfig
from diffproxy.proxy.evaluate import fidelity, held_out_set, predict
from diffproxy.proxy.network import count_parameters
from diffproxy.proxy.presets import Preset

L1_ONLY = TrainConfig(batch=8, perceptual_every=0, eval_n=8)
VARIANTS: dict[str, Preset] = {p.name: p for p in (
    Preset("sg2-small", NetworkConfig("stylegan2", 64, 128, cbase=4096, cmax=128), L1_ONLY,
           "StyleGAN2 (paper architecture) at 64², 128 channels, circular padding"),
    Preset("sg2-small-zero", NetworkConfig("stylegan2", 64, 128, cbase=4096, cmax=128, padding="zero"), L1_ONLY,
           "as sg2-small with zero padding"),
    Preset("fourier", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4), L1_ONLY,
           "Fourier features (K=32), gated by w, 4 FiLM per-pixel layers of 96"),
    Preset("fourier-refine", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4, refine=1),
           L1_ONLY, "as fourier, the last layer a 3×3 modulated circular conv"),
    Preset("fourier-wide", NetworkConfig("fourier", 64, 128, frequencies=32, width=160, depth=4), L1_ONLY,
           "as fourier with 160-wide layers"),
    Preset("fourier-fastmap", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4,
                                            mapping_lr_multiplier=1.0), L1_ONLY,
           "as fourier with the mapping MLP at full learning rate (lr multiplier 1, not 0.01)"),
    Preset("fourier-counts", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4, count_harmonics=3),
           L1_ONLY, "as fourier, + count features of the integer parameters (harmonics ½, 1, 2, 3)"),
    Preset("fourier-counts-fastmap", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4,
                                                   count_harmonics=3, mapping_lr_multiplier=1.0), L1_ONLY,
           "as fourier-counts with the mapping MLP at full learning rate"),
    Preset("fourier-counts-refine", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4, refine=1,
                                                  count_harmonics=3), L1_ONLY,
           "as fourier-counts, the last layer a 3×3 modulated circular conv"),
    Preset("fourier-counts-h6", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4, count_harmonics=6),
           L1_ONLY, "as fourier-counts with harmonics ½, 1, …, 6"),
    Preset("fourier-counts-perceptual4", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4,
                                                       count_harmonics=3),
           replace(L1_ONLY, perceptual_every=4), "as fourier-counts, + feature/style loss every 4th step"),
    Preset("fourier-perceptual4", NetworkConfig("fourier", 64, 128, frequencies=32, width=96, depth=4),
           replace(L1_ONLY, perceptual_every=4), "as fourier, + feature/style loss every 4th step"),
)}


def run_variant(preset: Preset, generator: str, cpu_budget: float, eval_every: float, eval_n: int) -> dict:
    held = held_out_set(generator, eval_n, preset.network.res, seed=0)
    perceptual = backbone = None
    if preset.train.perceptual_every:
        from diffproxy.perceptual import PerceptualLoss, load_backbone

        perceptual = PerceptualLoss(load_backbone("auto"))
        backbone = perceptual.backbone_name
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(tmp, OnlineBatches(generator, preset.network.res), preset, perceptual=perceptual,
                          backbone=backbone, adversarial=False)
        curve, spent, next_eval, wall0 = [], 0.0, 0.0, time.monotonic()
        while True:
            if spent >= next_eval or spent >= cpu_budget:
                trainer.network.eval()
                f = fidelity(predict(trainer.network, held.theta), held.images)
                trainer.network.train()
                curve.append({"cpu_s": round(spent, 1), "images_seen": trainer.progress.images_seen,
                              "l1": round(f["l1"], 4), "ssim": round(f["ssim"], 4)})
                print(json.dumps({"variant": preset.name, **curve[-1]}), flush=True)
                next_eval += eval_every
                if spent >= cpu_budget:
                    break
            t = time.process_time()
            trainer.step()
            spent += time.process_time() - t
    return {"variant": preset.name, "doc": preset.doc, "network": preset.network.to_json(),
            "train": preset.train.to_json(), "parameters": count_parameters(trainer.network),
            "backbone": backbone, "cpu_budget_s": cpu_budget, "wall_s": round(time.monotonic() - wall0, 1),
            "images_seen": trainer.progress.images_seen,
            "images_per_cpu_s": round(trainer.progress.images_seen / max(spent, 1e-9), 2),
            "final": curve[-1], "best_l1": min(c["l1"] for c in curve), "curve": curve}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma list of {', '.join(VARIANTS)}")
    ap.add_argument("--generator", default="brick")
    ap.add_argument("--cpu-budget", type=float, default=360.0, help="process CPU seconds per variant")
    ap.add_argument("--eval-every", type=float, default=30.0, help="CPU seconds between evaluations")
    ap.add_argument("--eval-n", type=int, default=128, help="held-out samples per evaluation")
    ap.add_argument("--merge", nargs="*", help="merge result files of earlier runs instead of training")
    ap.add_argument("--out", help="write the JSON here too")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.merge:
        parts = [json.loads(Path(p).read_text()) for p in args.merge]
        result = {**parts[0], "results": [r for p in parts for r in p["results"]]}
    else:
        torch.manual_seed(0)
        results = [run_variant(VARIANTS[v], args.generator, args.cpu_budget, args.eval_every, args.eval_n)
                   for v in args.variants.split(",")]
        result = {"benchmark": "proxy_presets", "generator": args.generator, "res": 64,
                  "budget": "process CPU seconds on 1 torch thread", "cpu_budget_s": args.cpu_budget,
                  "eval_n": args.eval_n, "metric": "held-out L1 / SSIM in [0, 1] (artist prior)",
                  "command": "python benchmarks/proxy_presets.py --cpu-budget "
                             f"{args.cpu_budget:g} --variants {args.variants}",
                  "results": results}
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
