"""Exact torch generators against the numpy ones: equality on artist-prior samples and speed.

    .venv/bin/python benchmarks/torch_generators.py [--res 256] [--n 100] [--batch 16] [--names brick ...]
        [--shared-counts] [--cpu-time] [--repeats 1]

For each generator with an exact torch version: the max |torch − numpy| over `--n` artist-prior
samples (seed = sample index, so per-tile randomness differs per sample), and images/s at one
torch thread for the numpy `render` one at a time, `render_torch` one at a time and
`render_torch` on a batch of `--batch` samples (under no_grad and with a backward pass). Prints
JSON. Timings are ratios for one run on one machine; the machine's load is not controlled.
With --shared-counts the timed batch keeps the first sample's discrete values (counts) for every
item, as when an optimiser varies the continuous parameters of one graph: one vectorised group.
With --cpu-time and --repeats N each figure is the best of N runs by this process's CPU clock,
which leaves out the time other processes take on a shared machine (not their use of its caches).
The timed functions take turns in each of the N rounds, so load changes reach them alike.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import time
from typing import Any, Callable

import numpy as np
import torch

from diffproxy import generators


def images_per_s(fns: dict[str, Callable[[], Any]], count: int, clock: Callable[[], float] = time.perf_counter,
                 repeats: int = 1) -> dict[str, float]:
    """`count` over the best of `repeats` timed runs of each function, after a warm-up run of each
    (first-call costs are not throughput). The functions take turns within each round, so a change
    in the machine's load reaches all of them alike rather than whichever ran during it."""
    for fn in fns.values():
        fn()
    best = dict.fromkeys(fns, math.inf)
    for _ in range(repeats):
        for name, fn in fns.items():
            start = clock()
            fn()
            best[name] = min(best[name], clock() - start)
    return {name: count / seconds for name, seconds in best.items()}


def measure(name: str, res: int, n: int, batch: int, shared_counts: bool,
            timed: Callable[[dict[str, Callable[[], Any]], int], dict[str, float]] = images_per_s) -> dict[str, Any]:
    g = generators.get(name)
    samples = g.space.sample(n, seed=0)
    worst = max(float(np.abs(g.render_torch(p, res, seed=i).numpy() - g.render(p, res, seed=i)).max())
                for i, p in enumerate(samples))
    chunk = samples[:batch]
    if shared_counts:
        counts = {s.name: chunk[0][s.name] for s in g.space if s.kind != "float"}
        chunk = [{**p, **counts} for p in chunk]
    stacked = {s.name: torch.tensor([float(p[s.name]) for p in chunk]) for s in g.space}
    floats = [s.name for s in g.space if s.kind == "float"]
    # The optimiser's case: the same batch with every count set to the first sample's (one group).
    same_counts = {k: v if k in floats else v[:1].expand(len(chunk)) for k, v in stacked.items()}

    def no_grad(fn: Callable[[], Any]) -> Callable[[], Any]:
        def run() -> None:
            with torch.no_grad():
                fn()
        return run

    def backward() -> None:
        leaves = {k: v.clone().requires_grad_(k in floats) for k, v in stacked.items()}
        g.render_torch(leaves, res).sum().backward()

    speed = timed({
        "numpy": lambda: [g.render(p, res) for p in chunk],
        "torch": no_grad(lambda: [g.render_torch(p, res) for p in chunk]),
        "torch_batched": no_grad(lambda: g.render_torch(stacked, res)),
        "torch_batched_same_counts": no_grad(lambda: g.render_torch(same_counts, res)),
        "torch_batched_backward": backward,
    }, len(chunk))
    return {"generator": name, "samples": n, "batch": len(chunk), "max_abs_diff": worst, "shared_counts": shared_counts,
            **{f"{key}_images_per_s": value for key, value in speed.items()},
            "batched_over_numpy": speed["torch_batched"] / speed["numpy"],
            "batched_backward_over_numpy": speed["torch_batched_backward"] / speed["numpy"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--n", type=int, default=100, help="artist-prior samples for the equality check")
    ap.add_argument("--batch", type=int, default=16, help="samples per timed batch")
    ap.add_argument("--names", nargs="*", default=None, help="generators (default: all with a torch version)")
    ap.add_argument("--shared-counts", action="store_true", help="time batches whose items share their counts")
    ap.add_argument("--cpu-time", action="store_true", help="time with the process's CPU clock, not the wall clock")
    ap.add_argument("--repeats", type=int, default=1, help="timed runs per figure; the best one counts")
    args = ap.parse_args()
    torch.set_num_threads(1)
    names = args.names or [n for n in generators.names() if generators.get(n).has_torch]
    timed = functools.partial(images_per_s, clock=time.process_time if args.cpu_time else time.perf_counter,
                              repeats=args.repeats)
    load_before = os.getloadavg()
    rows = [measure(n, args.res, args.n, args.batch, args.shared_counts, timed) for n in names]
    print(json.dumps({"res": args.res, "torch_threads": 1, "clock": "cpu" if args.cpu_time else "wall",
                      "repeats": args.repeats, "machine": platform.processor() or platform.machine(),
                      "torch": torch.__version__, "load_average_before_after": [load_before[0], os.getloadavg()[0]],
                      "results": rows}, indent=2))


if __name__ == "__main__":
    main()
