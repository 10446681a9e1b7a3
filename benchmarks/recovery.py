"""The recovery benchmark: synthetic targets from the graphs' own artist priors, recovered from the
graphs' defaults by each method. Prints JSON (one record per graph × target × method, and a summary).

    python benchmarks/recovery.py [--graphs red_brick paving_stones ...] [--targets 5] [--preset fast]
                                  [--methods ours match cmaes] [--out out/recovery] [--photos]

A target samples every optimisable parameter of the graph (generators and filters) from its artist
prior (fixed seeds), renders it with the real generators, and the method starts from the graph's
defaults. Every method is scored with one loss definition (`MaterialLoss` feature and style at the
preset's scales, real generators); `ints_exact` is the share of the generators' integer parameters
recovered exactly. `cmaes` gets the wall time `ours` took on the same target. `--photos` adds the CC0
scikit-image brick, gravel and grass photos as targets for the first graph.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from diffproxy.export import render_maps
from diffproxy.graph import Evaluator, load_graph
from diffproxy.images import load_image, save_png
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.target import Target, load_target
from diffproxy.perceptual import load_backbone

ROOT = Path(__file__).resolve().parent.parent
GRAPHS = ("red_brick", "paving_stones", "ceramic_tiles", "wood_planks", "scratched_metal", "cobblestone_arcs")


def synthetic_target(graph_name: str, index: int, res: int) -> tuple[Target, dict]:
    """Sample every optimisable parameter from its prior (seed = index) and render with real generators."""
    graph = load_graph(ROOT / "graphs" / f"{graph_name}.json")
    graph.set_all_modes("real")
    ev = Evaluator(graph)
    theta = ev.parameters()
    rng = np.random.default_rng(1000 + index)
    theta = theta.replace(theta_g=theta.sample_g(1, seed=1000 + index)[0],
                          theta_f=torch.tensor(np.clip(theta.theta_f.detach().numpy()
                                                       + rng.normal(0, 0.15, theta.theta_f.shape), 0, 1),
                                               dtype=theta.theta_f.dtype))
    theta.write_to(graph)
    with torch.no_grad():
        img = render_maps(Evaluator(graph).maps(res=res), graph.normal_convention)
    truth = {nid: dict(graph.params(nid)) for nid in graph.generator_nodes()}
    return Target(img, f"synthetic:{graph_name}:{index}", []), truth


def ints_exact(result, truth: dict) -> float | None:
    hits, total = 0, 0
    graph = result.graph
    for nid, params in truth.items():
        for name, value in params.items():
            spec = graph.nodes[nid].space[name]
            if spec.kind == "int" and name in graph.nodes[nid].optimize:
                total += 1
                hits += int(result.final_params[nid][name] == value)
    return hits / total if total else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graphs", nargs="+", default=list(GRAPHS))
    ap.add_argument("--targets", type=int, default=5)
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--methods", nargs="+", default=["ours", "match", "cmaes"])
    ap.add_argument("--out", default=str(ROOT / "out" / "recovery"))
    ap.add_argument("--photos", action="store_true")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    warnings.simplefilter("ignore", UserWarning)
    preset = get_preset(args.preset)
    backbone = load_backbone("auto")
    records = []
    jobs = [(g, i) for g in args.graphs for i in range(args.targets)]
    if args.photos:
        import skimage.data

        for name in ("brick", "gravel", "grass"):
            path = Path(args.out) / "photos" / f"{name}.png"
            save_png(path, getattr(skimage.data, name)() / 255.0)
            jobs.append((args.graphs[0], str(path)))
    for graph_name, which in jobs:
        if isinstance(which, int):
            target, truth = synthetic_target(graph_name, which, preset.res)
        else:
            target, truth = load_target(which, preset.res), {}
        ours_seconds = None
        for method in args.methods:
            out = Path(args.out) / graph_name / str(Path(str(which)).stem) / method
            t0 = time.perf_counter()
            r = run(ROOT / "graphs" / f"{graph_name}.json", target, preset=preset, method=method, out_dir=out,
                    force=True, backbone=backbone, progress=False,
                    time_budget=ours_seconds if method == "cmaes" else None)
            seconds = time.perf_counter() - t0
            if method == "ours":
                ours_seconds = seconds
            rec = {"graph": graph_name, "target": target.source, "method": method, "seconds": seconds,
                   "feature": r.final_loss["feature"], "style": r.final_loss["style"],
                   "initial_feature": r.initial_loss["feature"], "initial_style": r.initial_loss["style"],
                   "ints_exact": ints_exact(r, truth) if truth else None, "backbone": r.backbone}
            records.append(rec)
            print(json.dumps(rec), file=sys.stderr, flush=True)
    summary = {}
    for method in args.methods:
        rs = [r for r in records if r["method"] == method and r["target"].startswith("synthetic")]
        ints = [r["ints_exact"] for r in rs if r["ints_exact"] is not None]
        if rs:
            summary[method] = {"feature": float(np.mean([r["feature"] for r in rs])),
                               "style": float(np.mean([r["style"] for r in rs])),
                               "ints_exact": float(np.mean(ints)) if ints else None,
                               "seconds": float(np.mean([r["seconds"] for r in rs])), "n": len(rs)}
    if "ours" in summary and "match" in summary:
        summary["ours_over_match"] = {k: summary["ours"][k] / summary["match"][k] for k in ("feature", "style")}
    print(json.dumps({"preset": preset.name, "records": records, "summary": summary}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
