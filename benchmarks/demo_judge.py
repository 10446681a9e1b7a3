"""The held-out judges on demo runs' final graphs (issue 14: the demo's time with a result at least as good).

    python benchmarks/demo_judge.py out/demo_before out/demo_after

Each run folder's final graph (`stages/stage3.json`), rendered with the real generators at 128², is
compared with the demo photo at 128² by the judges the optimiser never sees, as `benchmarks/photos.py`
scores them (`photos.judge_record`: colour ΔE of the Lab means and spreads, the log-spectrum
distance, the held-out Gram judge, the polar-spectrum structure judge). Prints JSON: {folder:
{"colour_de", "colour_std_de", "spectrum", "judge", "structure", "counts": {node: {count: value}}}};
lower is better for every judge.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from diffproxy.commands.demo import DEMO_PHOTO
from diffproxy.graph import graph_from_json
from diffproxy.judge import HeldOutJudge, optimised_ints
from diffproxy.optimize.target import load_target

from photos import final_render, judge_record

JUDGE_RES = 128


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="demo run folders (diffproxy demo -o …)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    judge = HeldOutJudge()
    target = load_target(DEMO_PHOTO, JUDGE_RES).image
    out = {}
    for folder in args.runs:
        graph = graph_from_json(json.loads((folder / "stages" / "stage3.json").read_text()))
        counts: dict[str, dict[str, int]] = {}
        for nid, name in optimised_ints(graph):
            counts.setdefault(nid, {})[name] = graph.params(nid)[name]
        out[str(folder)] = {**judge_record(judge, final_render(graph, JUDGE_RES), target), "counts": counts}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
