"""What each stage of a run did to the nodes a noise source feeds (issue 13, item 5: speckle on photos).

    python benchmarks/noise_nodes.py out/photos/photo_brick/ours out/photos/photo_brick/ours_colour0.5 \
        [--also normal bricks]

    python benchmarks/noise_nodes.py out/photos/photo_brick/ours --swap [--preset quick]
    python benchmarks/noise_nodes.py out/photos/photo_brick/ours --sweep height.opacity 0 0.064 0.16 0.25 \
        [--stage stage2] [--preset quick]

For every run folder: the parameters of every node fed directly by a fixed noise source (perlin,
clouds, white noise, …: filter nodes with no inputs), plus the `--also` nodes, in the initial graph
and after each stage, and each generator's own output power (mean log10 of the radially averaged
power spectrum in the radius bands 1–8, 9–16, 17–32 cycles per image at 64²) from the real
generator and from its proxy at that stage's parameters: a proxy that draws its pattern fainter
than the real generator leaves Stage II short of texture energy. Prints JSON:
{folder: {stage: {"params": {node: params}, "power": {node: {"real": [...], "proxy": [...]}}}}}.

With `--swap`, instead: Stage II's objective (the preset's feature + α·style + γ·colour against the
run's target) at Stage II's generator parameters and placement, with Stage II's own
filter values and with Stage I's, each through the proxies and through the real generators:
{folder: {"proxy" | "real": {"stage2_filters" | "stage1_filters": {"total", "feature", "style",
"colour"}}}}. Filter moves that lower the objective through the proxies but raise it through the
real generators compensate for the proxies, not for the target.

With `--sweep NODE.PARAM VALUES…`, instead: that parameter set to each value in the run's `--stage`
graph, and for each the optimiser's Stage II objective (feature + α·style) and its terms against the
run's target, rendered with the real generators at the preset's resolution itself (`at_res`) and
supersampled 2× (`supersampled`), and through the proxies supersampled (`proxy_supersampled`), beside
the held-out judges at the benchmark's 128² (real generators: `judge`, `colour_de`, `spectrum`): which
loss rewards the speckle. {folder: [{"value", "at_res": {"objective", "feature", "style"}, …}]}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch
import torch.nn.functional as F

from diffproxy.graph import Evaluator, Graph, load_graph
from diffproxy.images import load_image
from diffproxy.judge import HeldOutJudge, colour_delta_e, radial_log_spectrum, spectrum_distance
from diffproxy.optimize import get_preset
from diffproxy.optimize.noise_hold import noise_fed_nodes
from diffproxy.optimize.problem import Problem
from diffproxy.perceptual import load_backbone

BANDS = ((0, 8), (8, 16), (16, 32))    # spectrum bins (radius − 1) at 64²

STAGE_ORDER = ("stage1", "init_search", "stage2", "polish", "stage3", "match", "grid", "cmaes")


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


def _run_target(folder: Path, res: int) -> torch.Tensor:
    """The run's target [1, 3, res, res]: its own `renders/target.png`, or (a run still going) the photo
    benchmark's `target.png` beside the run folder, area-averaged as photos.py does."""
    path = folder / "renders" / "target.png"
    path = path if path.exists() else folder.parent / "target.png"
    image = torch.from_numpy(load_image(path, "RGB")).permute(2, 0, 1)[None].float()
    return F.interpolate(image, size=(res, res), mode="area")


@torch.no_grad()
def filter_swap(folder: Path, preset_name: str) -> dict:
    """Stage II's objective with Stage II's and with Stage I's filter values, through proxies and real generators."""
    preset = get_preset(preset_name)
    target = _run_target(folder, preset.res)
    stage1, stage2 = (load_graph(folder / "stages" / f"{s}.json") for s in ("stage1", "stage2"))
    swapped = stage2.copy()
    for ref in Evaluator(stage2).parameters().refs_f:
        swapped.set_params(ref.node, {ref.name: stage1.params(ref.node)[ref.name]})
    backbone = load_backbone("auto")
    out: dict = {}
    for mode in ("proxy", "real"):
        for name, graph in (("stage2_filters", stage2.copy()), ("stage1_filters", swapped.copy())):
            graph.set_all_modes(mode)
            problem = Problem(graph, target, preset, backbone)
            terms = problem.score()
            total = problem.global_total({k: torch.tensor(v) for k, v in terms.items()})
            out.setdefault(mode, {})[name] = {"total": round(float(total), 5),
                                              **{k: round(v, 5) for k, v in terms.items()}}
    return out


@torch.no_grad()
def loss_sweep(folder: Path, stage: str, node: str, param: str, values: list[float], preset_name: str) -> list[dict]:
    """The optimiser's loss unsupersampled and supersampled, and the held-out judges, along one parameter."""
    preset = get_preset(preset_name)
    target = _run_target(folder, preset.res)
    target_judged = torch.from_numpy(load_image(folder.parent / "target.png", "RGB")).permute(2, 0, 1)[None].float()
    graph = load_graph(folder / "stages" / f"{stage}.json")
    graph.set_all_modes("real")
    backbone, judge = load_backbone("auto"), HeldOutJudge()
    rows = []
    for value in values:
        trial = graph.copy()
        trial.set_params(node, {param: value})
        row: dict = {"value": value}
        for name, factor, mode in (("at_res", 1, "real"), ("supersampled", 2, "real"), ("proxy_supersampled", 2, "proxy")):
            trial.set_all_modes(mode)
            problem = Problem(trial, target, dataclasses.replace(preset, supersample=factor), backbone)
            terms = problem.score()
            row[name] = {"objective": round(float(problem.global_total({k: torch.tensor(v) for k, v in terms.items()})), 5),
                         **{k: round(terms[k], 5) for k in ("feature", "style")}}
        trial.set_all_modes("real")
        render = Problem(trial, target_judged, dataclasses.replace(preset, supersample=1), backbone).render(
            res=target_judged.shape[-1]).clamp(0, 1)
        row |= {"judge": round(float(judge(render, target_judged)[0]), 5),
                "colour_de": round(float(colour_delta_e(render, target_judged)[0][0]), 3),
                "spectrum": round(float(spectrum_distance(render, target_judged)[0]), 4)}
        rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--also", nargs="*", default=[], help="further nodes to list")
    ap.add_argument("--swap", action="store_true", help="Stage II's objective with Stage II's / Stage I's filters")
    ap.add_argument("--preset", default="quick", help="with --swap/--sweep: the preset whose loss is scored")
    ap.add_argument("--sweep", nargs="+", metavar="NODE.PARAM VALUE", help="the loss along one parameter")
    ap.add_argument("--stage", default="stage2", help="with --sweep: the stage graph to start from")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    if args.sweep:
        node, _, param = args.sweep[0].partition(".")
        values = [float(v) for v in args.sweep[1:]]
        print(json.dumps({f: loss_sweep(Path(f), args.stage, node, param, values, args.preset)
                          for f in args.folders}, indent=2))
        return 0
    if args.swap:
        print(json.dumps({f: filter_swap(Path(f), args.preset) for f in args.folders}, indent=2))
        return 0
    print(json.dumps({f: stage_params(Path(f), args.also) for f in args.folders}, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
