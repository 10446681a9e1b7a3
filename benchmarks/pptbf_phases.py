"""Where a batched exact PPTBF render spends its time, per phase, in CPU seconds of this process.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/pptbf_phases.py [--res 256] [--n 16] [--repeats 2]

Renders `--n` artist-prior samples (sampling seed 0) in one `render_torch` batch under no_grad,
one torch thread, after a warm-up render of the same batch, and prints JSON: the CPU seconds of
the best of `--repeats` renders and, for that render, of each phase: set-up (cell table, kernels), turbulence, the first pass (candidates,
cell distances, the window pairs or the nearest points), the cell polygons, the second pass
(windows, kernels) and the coverage cut. Phases are timed by wrapping the functions that make
them up, so the figures include those functions' Python overhead and nothing else.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import time
from typing import Any, Callable

import torch

from diffproxy import generators
from diffproxy.generators import pptbf
from diffproxy.generators.pptbf import pattern

PHASES: dict[str, list[tuple[Any, str]]] = {
    "set-up": [(pattern.PPTBFPattern, "_prepare")],
    "turbulence": [(pattern, "distort")],
    "first pass": [(pattern.PPTBFPattern, "window_pairs"), (pattern.PPTBFPattern, "_nearest")],
    "cell polygons": [(pattern.PPTBFPattern, "_polygons")],
    "second pass": [(pattern.PPTBFPattern, "_windowed_value"), (pattern.PPTBFPattern, "_unwindowed_value")],
    "coverage cut": [(pptbf, "coverage_cut"), (pptbf, "coverage_mask")],
}


def timed(fn: Callable[..., Any], phase: str, spent: dict[str, float]) -> Callable[..., Any]:
    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        start = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[phase] += time.process_time() - start
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--n", type=int, default=16, help="artist-prior samples in the batch")
    ap.add_argument("--repeats", type=int, default=2, help="timed renders; the fastest one's phases are printed")
    args = ap.parse_args()
    torch.set_num_threads(1)
    g = generators.get("pptbf")
    samples = g.space.sample(args.n, seed=0)
    batch = {s.name: torch.tensor([float(p[s.name]) for p in samples]) for s in g.space}
    spent = dict.fromkeys(PHASES, 0.0)
    for phase, places in PHASES.items():
        for owner, attribute in places:
            setattr(owner, attribute, timed(getattr(owner, attribute), phase, spent))
    load_before = os.getloadavg()[0]
    with torch.no_grad():
        start = time.process_time()
        g.render_torch(batch, args.res)
        first_call = time.process_time() - start
        best: dict[str, float] = {}
        for _ in range(args.repeats):
            for phase in spent:
                spent[phase] = 0.0
            start = time.process_time()
            g.render_torch(batch, args.res)
            total = time.process_time() - start
            if not best or total < best["all"]:
                best = {**spent, "all": total}
    print(json.dumps({"res": args.res, "images": args.n, "torch_threads": 1, "clock": "cpu",
                      "first_call_cpu_s": first_call, "cpu_s": best, "images_per_cpu_s": args.n / best["all"],
                      "load_average_before_after": [load_before, os.getloadavg()[0]]}, indent=2))


if __name__ == "__main__":
    main()
