"""How many integer parameters of the recovery benchmark's targets are identifiable at all: the
ceiling of `ints_exact`. Prints JSON.

    python benchmarks/recovery_oracle.py [--preset quick] [--targets 5] [--joint 1024] [--start default|truth]

Every continuous parameter (filters and generators) is set to the target's true value, the integer
generator parameters to the graph's defaults (`--start truth`: to their true values, which asks
whether the truth is a local optimum of the loss), and the optimiser's polish search runs over the
counts alone with the real generators and the Stage II objective (each node's counts jointly up to
`--joint` combinations; 1: one at a time). What it misses, no method that shares the loss can be
sure to find; what it finds, a method with the right continuous parameters would.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

import numpy as np
import torch

from diffproxy.graph import load_graph
from diffproxy.judge import ints_exact, optimised_ints
from diffproxy.optimize import get_preset
from diffproxy.optimize.methods import _coordinate_descent
from diffproxy.optimize.problem import Problem
from diffproxy.perceptual import load_backbone

from recovery import GRAPHS, synthetic_target


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graphs", nargs="+", default=list(GRAPHS))
    ap.add_argument("--targets", type=int, default=5)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--joint", type=int, default=1024)
    ap.add_argument("--start", choices=("default", "truth"), default="default")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    warnings.simplefilter("ignore", UserWarning)
    preset, backbone = get_preset(args.preset), load_backbone("auto")
    records = []
    for graph_name in args.graphs:
        defaults = load_graph(graph_name)
        for index in range(args.targets):
            target, truth, graph = synthetic_target(graph_name, index, preset.res)
            counts = optimised_ints(graph)
            if args.start == "default":
                for nid, name in counts:
                    graph.set_params(nid, {name: defaults.params(nid)[name]})
            problem = Problem(graph, target.image, preset, backbone)
            theta = problem.evaluator.parameters()
            theta.project_()
            out = _coordinate_descent(problem, theta, None, 0, sweeps=5, joint_limit=args.joint)
            found = {nid: dict(graph.params(nid)) for nid in truth}
            rec = {"graph": graph_name, "target": target.source, "ints_exact": ints_exact(graph, found, truth),
                   "loss": out.best_loss, "sweeps": out.sweeps, "seconds": out.seconds,
                   "counts": {f"{nid}.{k}": [truth[nid][k], found[nid][k]] for nid, k in counts}}
            records.append(rec)
            print(json.dumps(rec), file=sys.stderr, flush=True)
    scored = [r["ints_exact"] for r in records if r["ints_exact"] is not None]
    per_graph = {g: float(np.mean([r["ints_exact"] for r in records if r["graph"] == g and r["ints_exact"] is not None]))
                 for g in args.graphs}
    print(json.dumps({"preset": preset.name, "start": args.start, "joint": args.joint, "backbone": backbone.name,
                      "ints_exact": float(np.mean(scored)), "per_graph": per_graph, "records": records}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
