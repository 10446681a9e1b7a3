"""What each stage of a run did to the nodes a noise source feeds (issue 13, item 5: speckle on photos).

    python benchmarks/noise_nodes.py out/photos/photo_brick/ours out/photos/photo_brick/ours_colour0.5 \
        [--also normal bricks]

For every run folder: the parameters of every node fed directly by a fixed noise source (perlin,
clouds, white noise, …: filter nodes with no inputs), plus the `--also` nodes, in the initial graph
and after each stage, and each generator's own output power (mean log10 of the radially averaged
power spectrum in the radius bands 1–8, 9–16, 17–32 cycles per image at 64²) from the real
generator and from its proxy at that stage's parameters: a proxy that draws its pattern fainter
than the real generator leaves Stage II short of texture energy. Prints JSON:
{folder: {stage: {"params": {node: params}, "power": {node: {"real": [...], "proxy": [...]}}}}}.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from diffproxy.filters import REGISTRY
from diffproxy.graph import Evaluator, Graph, load_graph
from diffproxy.judge import radial_log_spectrum

BANDS = ((0, 8), (8, 16), (16, 32))    # spectrum bins (radius − 1) at 64²

STAGE_ORDER = ("stage1", "init_search", "stage2", "polish", "stage3", "match", "grid", "cmaes")


def noise_fed_nodes(graph: Graph) -> list[str]:
    """Nodes with an input from a noise source (a filter node type with no inputs that is not optimised)."""
    sources = {nid for nid, node in graph.nodes.items()
               if node.type in REGISTRY.names() and not REGISTRY.get(node.type).inputs
               and not REGISTRY.get(node.type).optimizable}
    return [nid for nid, node in graph.nodes.items() if sources & set(node.inputs.values())]


@torch.no_grad()
def generator_power(graph: Graph) -> dict[str, dict[str, list[float]]]:
    """Per generator node: band powers of its output, real and proxy, at the graph's parameters."""
    graph = graph.copy()
    out: dict[str, dict[str, list[float]]] = {n: {} for n in graph.generator_nodes()}
    for mode in ("real", "proxy"):
        for n in graph.generator_nodes():
            graph.set_mode(n, mode)
        images = Evaluator(graph).outputs(None, 64, nodes=list(out))
        for n in out:
            spectrum = radial_log_spectrum(images[n][:, :1].expand(-1, 3, -1, -1).clamp(0, 1))[0]
            out[n][mode] = [round(float(spectrum[a:b].mean()), 3) for a, b in BANDS]
    return out


def stage_params(folder: Path, also: list[str]) -> dict:
    initial = load_graph(folder / "initial_graph.json")
    nodes = noise_fed_nodes(initial) + [n for n in also if n in initial.nodes]
    graphs = {"initial": initial} | {s: load_graph(folder / "stages" / f"{s}.json") for s in STAGE_ORDER
                                     if (folder / "stages" / f"{s}.json").exists()}
    return {stage: {"params": {n: dict(g.params(n)) for n in nodes}, "power": generator_power(g)}
            for stage, g in graphs.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--also", nargs="*", default=[], help="further nodes to list")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    print(json.dumps({f: stage_params(Path(f), args.also) for f in args.folders}, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
