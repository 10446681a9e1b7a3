"""`diffproxy batch`: many photos against one or more graphs, one resumable run folder per pair."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..batch import AUTO, OUTCOMES, batch_items, parse_shard, run_batch, shard
from ..optimize import PRESETS, get_preset
from ..optimize.methods import DEFAULT_METHOD, METHODS
from .colour_weight_arg import add_colour_weight_argument, with_colour_weight
from .device_arg import add_device_argument
from .optimize import METHOD_HELP
from .output_options import add_output_options, emit

NAME = "batch"
HELP = "optimise every (photo, graph) pair into OUT/<photo>--<graph>/, resumable, with an index.html gallery"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("photos", nargs="+", metavar="PHOTO", help="target photos, or folders of them")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="batch folder: one run folder per item")
    p.add_argument("--graphs", nargs="+", default=[AUTO], metavar="GRAPH",
                   help="bundled example names or graph files, each run against every photo; 'auto': the "
                   "bundled example that ranks best for each photo (Stage I plus the init search, as "
                   "`optimize auto`), chosen when the item runs and kept in OUT/<item>.ranking.json")
    p.add_argument("--jobs", type=int, default=1, help="items run in parallel worker processes, one torch thread each")
    p.add_argument("--shard", metavar="I/N", default="0/1",
                   help="run only items I, I+N, I+2N, … of the batch, so N machines (an array job) can split "
                   "it; every machine lists the same items")
    p.add_argument("--preset", choices=tuple(PRESETS), default="fast", help="optimisation preset of every item")
    p.add_argument("--method", choices=tuple(METHODS), default=DEFAULT_METHOD, help=METHOD_HELP)
    p.add_argument("--seed", type=int, default=0, help="seed of every item's run")
    add_colour_weight_argument(p)
    add_device_argument(p)
    add_output_options(p)


def run(args: argparse.Namespace) -> int:
    preset = with_colour_weight(get_preset(args.preset), args.colour_weight)
    index, count = parse_shard(args.shard)
    items = batch_items(args.photos, args.graphs, args.output)
    mine = shard(items, index, count)
    outcomes = run_batch(mine, items, args.output, method=args.method, preset=preset, seed=args.seed,
                         device=args.device, jobs=args.jobs, progress=not (args.quiet or args.json))
    failed = [o for o in outcomes if o.state == "failed"]
    for o in failed:
        print(f"diffproxy batch: item {o.item} failed: {o.error}", file=sys.stderr)
    counts = {s: sum(o.state == s for o in outcomes) for s in OUTCOMES}
    gallery = str(Path(args.output) / "index.html")
    emit(args, {"output": str(args.output), "shard": f"{index}/{count}", "items": [o.to_json() for o in outcomes],
                "counts": counts, "gallery": gallery},
         [f"shard {index}/{count}: {len(mine)} of {len(items)} items: "
          + ", ".join(f"{n} {s}" for s, n in counts.items()), f"gallery: {gallery}"])
    return 1 if failed else 0
