"""Forward + backward time of every example graph, split into generators/proxies, filters and renderer,
against one VGG19 forward + backward at the same resolution. Prints JSON.

    python benchmarks/graph_speed.py [--res 256] [--threads 2] [--repeats 5] [--mode auto|real|proxy]

Each part is timed on its own: the generator nodes (backward into θ_g when they are proxies), the
filter nodes with the generator outputs as leaves (backward into θ_f and those leaves), and the
renderer with the maps as leaves. Fixed noise sources, and real generator renders at an unchanged
θ_g, are cached by the evaluator, as they are during an optimisation; a real generator's uncached
render time is reported beside. `auto` uses a node's proxy when one loads and the real generator
otherwise.
The issue's target: graph + render well under half of one VGG19 forward + backward.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path
from typing import Callable

import torch

from diffproxy.errors import DiffproxyError
from diffproxy.render import render_maps
from diffproxy.graph import Evaluator, GraphParameters, load_graph
from diffproxy.graph.examples import EXAMPLES_DIR
from diffproxy.perceptual import load_backbone



def median_seconds(fn: Callable[[], None], repeats: int) -> float:
    fn()                                                     # warm-up (allocations, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def weighted_sum(images: dict[str, torch.Tensor]) -> torch.Tensor:
    """A loss that touches every pixel of every image with a different weight."""
    return sum((img * torch.linspace(0.5, 1.5, img.shape[-1])).mean() for img in images.values())


def leaves(images: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone().requires_grad_(True) for k, v in images.items()}


def choose_modes(ev: Evaluator, mode: str) -> dict[str, str]:
    """Set every generator node's mode; 'auto' tries the proxy and keeps the real generator if none loads."""
    chosen = {}
    for nid in ev.graph.generator_nodes():
        want = "real" if mode == "real" else "proxy"
        ev.graph.set_mode(nid, want)
        if want == "proxy":
            try:
                ev.outputs(nodes=[nid], res=16)
            except DiffproxyError:
                if mode == "proxy":
                    raise
                ev.graph.set_mode(nid, "real")
        chosen[nid] = ev.graph.mode(nid)
    return chosen


def time_graph(path: Path, res: int, repeats: int, mode: str) -> dict:
    graph = load_graph(path)
    ev = Evaluator(graph)
    modes = choose_modes(ev, mode)
    theta: GraphParameters = ev.parameters()
    gens = graph.generator_nodes()

    def generators() -> None:
        out = ev.outputs(theta, res=res, nodes=gens)
        loss = weighted_sum(out)
        if loss.requires_grad:
            loss.backward()

    gen_out = ev.outputs(theta, res=res, nodes=gens)

    def filters() -> None:
        weighted_sum(ev.maps(theta, res=res, overrides=leaves(gen_out))).backward()

    maps = ev.maps(theta, res=res)

    def renderer() -> None:
        weighted_sum({"render": render_maps(leaves(maps), graph.normal_convention)}).backward()

    parts = {"generators": median_seconds(generators, repeats), "filters": median_seconds(filters, repeats),
             "renderer": median_seconds(renderer, repeats)}
    uncached = {nid: median_seconds(lambda nid=nid: graph.nodes[nid].definition.render(
                    graph.params(nid), res, graph.generator_seed(nid)), repeats)
                for nid, m in modes.items() if m == "real"}
    return {"nodes": len(graph.nodes), "generator_modes": modes, "theta_g": len(theta.refs_g),
            "theta_f": len(theta.refs_f), "seconds": parts, "total_seconds": sum(parts.values()),
            "real_render_uncached_seconds": uncached}


def time_vgg(res: int, repeats: int) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        backbone = load_backbone("auto")
    x = torch.rand(1, 3, res, res)

    def step() -> None:
        img = x.clone().requires_grad_(True)
        sum(f.mean() for f in backbone(img).values()).backward()

    return {"backbone": backbone.name, "seconds": median_seconds(step, repeats)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--res", type=int, default=256)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--mode", choices=("auto", "real", "proxy"), default="auto")
    p.add_argument("--graphs", nargs="*", type=Path, default=sorted(EXAMPLES_DIR.glob("*.json")))
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    vgg = time_vgg(args.res, args.repeats)
    graphs = {}
    for path in args.graphs:
        r = time_graph(path, args.res, args.repeats, args.mode)
        r["ratio_to_vgg19"] = round(r["total_seconds"] / vgg["seconds"], 3)
        graphs[path.stem] = r
    print(json.dumps({"benchmark": "graph_speed", "res": args.res, "threads": args.threads, "repeats": args.repeats,
                      "torch": torch.__version__, "cpu": platform.processor() or platform.machine(),
                      "vgg19_forward_backward": vgg, "graphs": graphs,
                      "max_ratio_to_vgg19": max(g["ratio_to_vgg19"] for g in graphs.values())}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
