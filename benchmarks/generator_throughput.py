"""Generator throughput for dataset generation (issue 2, Performance): images/s at 256² per registered
generator, through `render_batch` in one process and with worker processes, and the projected hours
for a 300,000-image dataset. The target is under 1 hour (≥ 83.3 images/s) for brick, tiles, stripes.

    .venv/bin/python benchmarks/generator_throughput.py [--res 256] [--n 64] [--workers 2]

Prints JSON. Each measurement stops after `--n` images or `--seconds`, whichever comes first, so
the default run takes a few seconds per generator. Pool start-up is not timed (a dataset run pays
it once); everything else a dataset worker does to render images is. `images_per_cpu_s` (images
per CPU-second of the batched run) is the figure to trust on a machine shared with other jobs.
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
    """Render `params` in batches until done or `seconds` passed: (images, wall s, CPU s)."""
    gen = generators.get(name)
    done, start, cpu = 0, time.perf_counter(), time.process_time()
    while done < len(params) and time.perf_counter() - start < seconds:
        done += len(gen.render_batch(params[done:done + BATCH], res, seed=0))
    return done, time.perf_counter() - start, time.process_time() - cpu


def _render_job(job: tuple[str, int, list[dict], float]) -> tuple[int, float, float]:
    return render_timed(*job)


def measure(name: str, res: int, n: int, workers: int, seconds: float, pool) -> dict[str, Any]:
    gen = generators.get(name)
    params = gen.space.sample(n, seed=0)
    gen.render_batch(params[:1], res)  # warm-up: first-call costs are not throughput
    count, elapsed, cpu = render_timed(name, res, params, seconds)
    batched = count / elapsed

    pool.map(_render_job, [(name, res, params[:1], seconds)] * workers)  # warm the workers up
    share = max(1, n // workers)
    jobs = [(name, res, params[w * share:(w + 1) * share], seconds) for w in range(workers)]
    start = time.perf_counter()
    results = pool.map(_render_job, jobs)
    pooled_count = sum(r[0] for r in results)
    pooled = pooled_count / (time.perf_counter() - start)

    best = max(batched, pooled)
    return {
        "images_per_s_batched": round(batched, 2),
        "images_per_cpu_s": round(count / cpu, 2),
        f"images_per_s_{workers}_workers": round(pooled, 2),
        "hours_for_300k_batched": round(DATASET_IMAGES / batched / 3600, 3),
        f"hours_for_300k_{workers}_workers": round(DATASET_IMAGES / pooled / 3600, 3),
        "meets_1h_target": bool(best >= TARGET_IMAGES_PER_S) if name in TARGETED else None,
        "images_timed": [count, pooled_count],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--n", type=int, default=256, help="images per measurement at most (default 256)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--seconds", type=float, default=2.0, help="time limit per measurement (default 2)")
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
