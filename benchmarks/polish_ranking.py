"""How a polish's joint count block ranks its candidates under several scorings (issue 14: the demo's time).

    python benchmarks/polish_ranking.py out/demo [--stage stage2] [--preset fast] \
        [--scorings 64 32ss64 32ss 32 128]

From the run folder's `--stage` graph (placement included) against the demo photo: the first joint
block of counts that the polish scans (each generator node's counts over their whole artist range,
every other parameter where the stage left it), each candidate scored with the Stage II objective as
`Problem.objective` does at each scoring: `64` drawn and scored at 64² (the fast polish's), `32ss64`
scored at 32² drawn at 64² and area-averaged (`CoarseFirst`'s ranking in that polish), `32ss` the same
drawn at the preset's 128², `32` drawn at 32², `128` at the preset's 128². Prints JSON: {scoring: {"seconds_per_point", "top": [[counts, loss] × 5], "rank_of":
{other scoring: the rank here of that scoring's best (0: first)}}}. Whether a coarse scoring keeps the
fine one's best among its first few is what the coarse-first polish needs (`polish_confirm`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from diffproxy.commands.demo import DEMO_PHOTO
from diffproxy.graph import graph_from_json
from diffproxy.optimize import get_preset
from diffproxy.optimize.problem import Problem
from diffproxy.optimize.scan import scan_blocks
from diffproxy.optimize.target import load_target
from diffproxy.perceptual import load_backbone

# name → (scored at, supersampled, drawn at)
SCORINGS = {"64": (64, False, None), "32ss64": (32, True, 64), "32ss": (32, True, None), "32": (32, False, None),
            "128": (None, False, None)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a run folder (diffproxy demo -o …)")
    ap.add_argument("--stage", default="stage2")
    ap.add_argument("--scorings", nargs="+", choices=tuple(SCORINGS), default=list(SCORINGS))
    ap.add_argument("--preset", default="fast")
    args = ap.parse_args()
    torch.set_num_threads(1)

    graph = graph_from_json(json.loads((args.run / "stages" / f"{args.stage}.json").read_text()))
    preset = get_preset(args.preset)
    problem = Problem(graph, load_target(DEMO_PHOTO, preset.res, graph.normal_convention).image, preset,
                      load_backbone("auto"))
    problem.set_generator_mode("real")
    theta = problem.evaluator.parameters()
    theta.project_()
    blocks, candidates = scan_blocks(theta, None, 0, 1024)
    block = next(b for b in blocks if len(b) > 1)
    x0 = theta.theta_g.detach().cpu().double().numpy()
    points = np.stack(np.meshgrid(*[candidates(j, x0[j]) for j in block], indexing="ij"), -1).reshape(-1, len(block))
    trial = np.repeat(x0[None], len(points), 0)
    trial[:, block] = points
    rows = torch.tensor(trial, dtype=theta.theta_g.dtype)
    specs = [theta.refs_g[j].spec for j in block]
    counts = [[round(s.artist_low + v * s.span) for s, v in zip(specs, p)] for p in points]

    losses, seconds = {}, {}
    for name in args.scorings:
        res, supersample, drawn_at = SCORINGS[name]
        t0 = time.perf_counter()
        losses[name] = np.concatenate([problem.objective(theta.replace(theta_g=rows[i:i + preset.init_batch]), res,
                                                         supersample, drawn_at)
                                       for i in range(0, len(rows), preset.init_batch)])
        seconds[name] = (time.perf_counter() - t0) / len(rows)
    best = {name: int(np.argmin(v)) for name, v in losses.items()}
    print(json.dumps({name: {"seconds_per_point": seconds[name],
                             "top": [[counts[i], float(v[i])] for i in np.argsort(v, kind="stable")[:5]],
                             "rank_of": {other: int((v < v[b]).sum()) for other, b in best.items()}}
                      for name, v in losses.items()}, indent=1))


if __name__ == "__main__":
    main()
