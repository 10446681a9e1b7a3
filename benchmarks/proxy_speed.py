"""Proxy speed on this machine, as JSON: training throughput of the cpu preset, the share of step time
spent in the perceptual loss, and forward+backward time of one proxy call at batch 1 per preset.

    python benchmarks/proxy_speed.py [--threads 2] [--steps 12] [--generator brick]

Both wall-clock and process-CPU figures are printed: on a shared machine the wall figures include
waiting for the cores, the CPU ones do not (with T threads, CPU seconds ≈ T × busy wall seconds).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from dataclasses import replace

import torch

from diffproxy import generators
from diffproxy.proxy import PRESETS, ProxyNetwork, Trainer
from diffproxy.proxy.batches import OnlineBatches
from diffproxy.proxy.network import count_parameters


def timed(fn, repeats: int) -> tuple[float, float]:
    """Median wall and CPU seconds of `fn()` over `repeats` calls (after one warm-up call)."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus)


def training_steps(generator: str, perceptual_every: int, steps: int, perceptual, backbone) -> tuple[float, float, int]:
    preset = PRESETS["cpu"]
    preset = replace(preset, train=replace(preset.train, perceptual_every=perceptual_every, eval_n=8))
    with tempfile.TemporaryDirectory() as tmp:
        t = Trainer(tmp, OnlineBatches(generator, preset.network.res), preset, adversarial=False,
                    perceptual=perceptual if perceptual_every else None, backbone=backbone if perceptual_every else None)
        wall, cpu = timed(t.step, steps)
    return wall, cpu, preset.train.batch


def proxy_call(preset_name: str, space, repeats: int) -> dict:
    """θ → image → scalar, backward to θ only (frozen weights), as the optimiser calls it."""
    cfg = PRESETS[preset_name].network
    net = ProxyNetwork.for_space(space, cfg).eval().requires_grad_(False)
    theta = torch.rand(1, len(space), requires_grad=True)

    def call():
        theta.grad = None
        net(theta).mean().backward()

    wall, cpu = timed(call, repeats)
    return {"res": cfg.res, "arch": cfg.arch, "parameters": count_parameters(net),
            "fwd_bwd_wall_ms": round(1e3 * wall, 1), "fwd_bwd_cpu_ms": round(1e3 * cpu, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=12, help="timed training steps per configuration")
    ap.add_argument("--generator", default="brick")
    ap.add_argument("--repeats", type=int, default=5, help="timed proxy calls per preset")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    from diffproxy.perceptual import PerceptualLoss, load_backbone

    perceptual = PerceptualLoss(load_backbone("auto"))
    every = PRESETS["cpu"].train.perceptual_every
    with_p = training_steps(args.generator, 1, args.steps, perceptual, perceptual.backbone_name)
    without_p = training_steps(args.generator, 0, args.steps, perceptual, perceptual.backbone_name)
    batch = with_p[2]

    def throughput(t_with: float, t_without: float) -> dict:
        amortised = t_without + (t_with - t_without) / every if every else t_without
        return {"step_with_perceptual_s": round(t_with, 3), "step_l1_only_s": round(t_without, 3),
                "perceptual_share_of_a_step_using_it": round(1 - t_without / t_with, 3),
                f"perceptual_share_at_preset_every_{every}": round((amortised - t_without) / amortised, 3),
                "images_per_s_preset_recipe": round(batch / amortised, 2),
                "images_per_s_perceptual_every_step": round(batch / t_with, 2),
                "images_per_s_l1_only": round(batch / t_without, 2)}

    result = {
        "benchmark": "proxy_speed", "threads": args.threads, "generator": args.generator,
        "load_average_1min": round(os.getloadavg()[0], 2), "backbone": perceptual.backbone_name,
        "cpu_preset": {"batch": batch, "res": PRESETS["cpu"].network.res, "perceptual_every": every,
                       "wall": throughput(with_p[0], without_p[0]),
                       "cpu_time": throughput(with_p[1], without_p[1]),
                       "note": "cpu_time divides by process CPU seconds (all threads summed)"},
        "proxy_call_batch1": {name: proxy_call(name, generators.get(args.generator).space, args.repeats)
                              for name in PRESETS},
        "command": "python benchmarks/proxy_speed.py --threads "
                   f"{args.threads} --steps {args.steps} --generator {args.generator}",
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
