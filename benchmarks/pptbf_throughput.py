"""PPTBF throughput: images/s at 256² (default) through `render_batch`, per device and per tiling family.

    .venv/bin/python benchmarks/pptbf_throughput.py [--res 256] [--n 32] [--threads 1] [--device cpu cuda]

Prints JSON. Parameters come from the artist prior (seed 0), so the mix of tilings, kernel counts
and window settings is the one a proxy dataset sees. `images_per_cpu_s` (images per CPU-second) is
the figure to trust on a machine shared with other jobs; CUDA timings synchronise the device.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

import torch

from diffproxy import generators
from diffproxy.generators.pptbf import PPTBFGenerator
from diffproxy.generators.pptbf.tilings import TILINGS


def timed(gen: PPTBFGenerator, params: list[dict], res: int) -> tuple[float, float]:
    """(wall s, CPU s) to render `params` in batches of 8."""
    wall, cpu = time.perf_counter(), time.process_time()
    for start in range(0, len(params), 8):
        gen.render_batch(params[start:start + 8], res)
    if gen.device.type == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - wall, time.process_time() - cpu


def measure(device: str, res: int, n: int) -> dict[str, Any]:
    gen = PPTBFGenerator(device)
    params = generators.get("pptbf").space.sample(n, seed=0)
    gen.render_batch(params[:2], res)  # warm-up: first-call costs are not throughput
    wall, cpu = timed(gen, params, res)
    families: dict[str, float] = {}
    for family in dict.fromkeys(t.family for t in TILINGS):
        indices = [i for i, t in enumerate(TILINGS) if t.family == family]
        subset = [{**p, "tiling": indices[k % len(indices)]} for k, p in enumerate(params[:8])]
        family_wall, family_cpu = timed(gen, subset, res)
        families[family] = round(len(subset) / (family_wall if gen.device.type == "cuda" else family_cpu), 2)
    rate = "images_per_s_by_family" if gen.device.type == "cuda" else "images_per_cpu_s_by_family"
    return {"images_per_s": round(n / wall, 2), "images_per_cpu_s": round(n / cpu, 2),
            "ms_per_image": round(1000 * wall / n, 1), rate: families, "images_timed": n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--n", type=int, default=32, help="images per measurement (default 32)")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: one dataset worker)")
    ap.add_argument("--device", nargs="*", default=None, help="devices (default: cpu, and cuda if available)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    devices = args.device or (["cpu", "cuda"] if torch.cuda.is_available() else ["cpu"])
    report: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "torch": torch.__version__,
                    "threads": args.threads,
                    "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None},
        "res": args.res, "devices": {d: measure(d, args.res, args.n) for d in devices},
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
