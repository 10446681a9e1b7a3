"""Generator throughput for dataset generation: images/s at 256² per registered
generator, through `render_batch` in one process and with worker processes, and the projected hours
for a 300,000-image dataset. The target is under 1 hour (≥ 83.3 images/s) for brick, tiles, stripes.

    .venv/bin/python benchmarks/generator_throughput.py [--res 256] [--n 64] [--workers 2]

Prints JSON. Each measurement stops after `--n` images or about `--seconds`, whichever comes
first, so the default run takes a few seconds per generator (plus a warm-up image and at most one
batch past the limit: a generator that needs seconds per image takes that long). Pool start-up and
warm-up are not timed (a dataset run pays them once). `images_per_cpu_s` (batched run, per
CPU-second) and the `free_cores` projection from it are the figures to trust on a machine shared
with other jobs; the wall-clock figures are what this machine gave at that moment.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import time
from typing import Any

import numpy as np

from diffproxy import generators

DATASET_IMAGES = 300_000
TARGET_IMAGES_PER_S = DATASET_IMAGES / 3600.0
TARGETED = ("brick", "tile_paraboloid", "tile_brick", "stripes")
BATCH = 8


def render_timed(name: str, res: int, params: list[dict], seconds: float) -> tuple[int, float, float]:
    """Render `params` until done or `seconds` passed: (images, wall s, CPU s).

    One untimed warm-up image first (first-call costs are not throughput); batches then grow 1, 2,
    4 ... `BATCH`, so a generator that takes seconds per image still stops near the time limit.
    """
    gen = generators.get(name)
    gen.render_batch(params[:1], res, seed=0)
    done, batch, start, cpu = 0, 1, time.perf_counter(), time.process_time()
    while done < len(params) and time.perf_counter() - start < seconds:
        done += len(gen.render_batch(params[done:done + batch], res, seed=0))
        batch = min(2 * batch, BATCH)
    return done, time.perf_counter() - start, time.process_time() - cpu


def _render_job(job: tuple[str, int, list[dict], float]) -> tuple[int, float, float]:
    return render_timed(*job)


def measure(name: str, res: int, n: int, workers: int, seconds: float, pool) -> dict[str, Any]:
    params = generators.get(name).space.sample(n, seed=0)
    count, wall, cpu = render_timed(name, res, params, seconds)
    batched = count / wall
    share = max(1, n // workers)
    results = pool.map(_render_job, [(name, res, params[w * share:(w + 1) * share], seconds)
                                     for w in range(workers)])
    pooled = sum(c / w for c, w, _ in results)  # the workers ran side by side
    per_cpu_s = count / max(cpu, 1e-9)
    return {
        "images_per_s_batched": round(batched, 2),
        f"images_per_s_{workers}_workers": round(pooled, 2),
        "images_per_cpu_s": round(per_cpu_s, 2),
        "hours_for_300k_batched": round(DATASET_IMAGES / batched / 3600, 3),
        f"hours_for_300k_{workers}_workers": round(DATASET_IMAGES / pooled / 3600, 3),
        f"hours_for_300k_{workers}_free_cores": round(DATASET_IMAGES / (workers * per_cpu_s) / 3600, 3),
        "meets_1h_target": bool(max(batched, pooled) >= TARGET_IMAGES_PER_S) if name in TARGETED else None,
        "images_timed": [count, sum(c for c, _, _ in results)],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--n", type=int, default=256, help="images per measurement at most (default 256)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--seconds", type=float, default=1.5, help="time limit per measurement (default 1.5)")
    ap.add_argument("--generators", nargs="*", default=None, help="subset of generators (default all)")
    args = ap.parse_args()
    names = args.generators or generators.names()
    report: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "processor": platform.processor(),
                    "python": platform.python_version(), "numpy": np.__version__},
        "res": args.res, "workers": args.workers,
        "target_images_per_s": round(TARGET_IMAGES_PER_S, 2), "targeted": list(TARGETED),
        "generators": {},
    }
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for name in names:
            report["generators"][name] = measure(name, args.res, args.n, args.workers, args.seconds, pool)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
