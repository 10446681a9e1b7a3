"""Whether fusing the exact PPTBF's per-chunk chains would pay: torch.compile and chunk sizes against eager.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/pptbf_compile.py [--res 256] [--n 16] [--repeats 2]
        [--chunk-budgets 14 16 17 18] [--no-compile]

Three measurements, CPU seconds of this process, one torch thread, no_grad, `--n` artist-prior
samples (sampling seed 0) in one `render_torch` batch; prints JSON:

- `elementwise`: ns per element of single torch operations (exp, log, a multiply-add) and of the
  general-norm distance chain (three logs, three exponentials) on a (7000, 36) tensor, eager and
  under `torch.compile` (inductor): which of them fusion speeds up.
- `chunk_budget`: the eager render with the per-chunk element budget (`pattern.CHUNK_BUDGET`) at
  2^k for each `--chunk-budgets` k (chunks that fit the L2 cache, or not).
- `compiled`: the render with the per-chunk methods of the first pass (`window_pairs`,
  `_nearest`) and of the second (`_windowed_value`, `_unwindowed_value`) under
  `torch.compile(dynamic=True)`: the first call (compilation) and the best later one, against eager,
  and the images' max |Δ|. The first call counts the CPU time of inductor's compile worker
  subprocesses too (`first_call_children_s`, those that ended during the call).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from typing import Any, Callable

import torch

from diffproxy import generators
from diffproxy.generators.pptbf import pattern
from diffproxy.generators.pptbf.window import power

PER_CHUNK = ("window_pairs", "_nearest", "_windowed_value", "_unwindowed_value")


def child_cpu_seconds() -> float:
    """User and system CPU seconds of this process's ended child processes (inductor's compile workers)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def cpu_seconds(fn: Callable[[], Any], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        fn()
        best = min(best, time.process_time() - start)
    return best


def general_norm(dx: torch.Tensor, dy: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    return power(power(dx.abs(), p) + power(dy.abs(), p), 1.0 / p)


def elementwise(repeats: int) -> dict[str, dict[str, float]]:
    dx, dy = (torch.rand(7000, 36) - 0.5) * 20, (torch.rand(7000, 36) - 0.5) * 20
    p = torch.tensor(1.7)
    chains: dict[str, Callable[..., torch.Tensor]] = {
        "exp": lambda a, b, p: torch.exp(a), "log": lambda a, b, p: torch.log(a.abs()),
        "multiply_add": lambda a, b, p: a * a + b * b, "general_norm": general_norm}
    out = {}
    for name, chain in chains.items():
        compiled = torch.compile(chain, dynamic=False)
        compiled(dx, dy, p)
        out[name] = {mode: cpu_seconds(lambda fn=fn: [fn(dx, dy, p) for _ in range(20)], repeats) / 20 / dx.numel() * 1e9
                     for mode, fn in (("eager", chain), ("compiled", compiled))}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--n", type=int, default=16, help="artist-prior samples in the batch")
    ap.add_argument("--repeats", type=int, default=2, help="timed runs; the fastest counts")
    ap.add_argument("--chunk-budgets", type=int, nargs="*", default=[14, 16, 17, 18], help="log2 of CHUNK_BUDGET")
    ap.add_argument("--no-compile", action="store_true", help="leave out the torch.compile measurements")
    args = ap.parse_args()
    torch.set_num_threads(1)
    g = generators.get("pptbf")
    samples = g.space.sample(args.n, seed=0)
    batch = {s.name: torch.tensor([float(p[s.name]) for p in samples]) for s in g.space}
    load_before = os.getloadavg()[0]
    result: dict[str, Any] = {"res": args.res, "images": args.n, "torch_threads": 1, "clock": "cpu",
                              "torch": torch.__version__}

    def render() -> torch.Tensor:
        with torch.no_grad():
            return g.render_torch(batch, args.res)

    reference = render()
    budget = pattern.CHUNK_BUDGET["cpu"]
    result["chunk_budget"] = {}
    for k in args.chunk_budgets:
        pattern.CHUNK_BUDGET["cpu"] = 1 << k
        result["chunk_budget"][f"2^{k}"] = cpu_seconds(render, args.repeats)
    pattern.CHUNK_BUDGET["cpu"] = budget
    if not args.no_compile:
        result["elementwise_ns_per_element"] = elementwise(args.repeats)
        eager = cpu_seconds(render, args.repeats)
        torch._dynamo.config.recompile_limit = 64
        for name in PER_CHUNK:
            setattr(pattern.PPTBFPattern, name, torch.compile(getattr(pattern.PPTBFPattern, name), dynamic=True))
        start, children = time.process_time(), child_cpu_seconds()
        compiled_images = render()
        first, children = time.process_time() - start, child_cpu_seconds() - children
        result["compiled"] = {"eager_s": eager, "first_call_s": first, "first_call_children_s": children, "later_s": cpu_seconds(render, args.repeats),
                              "max_abs_diff": float((compiled_images - reference).abs().max())}
    result["load_average_before_after"] = [load_before, os.getloadavg()[0]]
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
