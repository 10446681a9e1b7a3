"""`diffproxy dataset`: write a sharded training dataset of a generator (parallel, resumable)."""

from __future__ import annotations

import argparse
import math
import os

from ..data import write_dataset
from ..errors import DatasetError
from ..params import PRIORS

NAME = "dataset"
HELP = "write a sharded (θ, image) dataset of a generator; reruns resume, shard subsets merge"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="generator name (see `diffproxy generators`)")
    p.add_argument("-n", type=int, required=True, help="number of images in the whole dataset")
    p.add_argument("-o", "--output", required=True, help="dataset folder")
    p.add_argument("--res", type=int, default=256, help="image resolution (default 256)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes, each rendering whole shards (default: all cores)")
    p.add_argument("--seed", type=int, default=0,
                   help="parameter-sampling seed; shard i samples from a hash of (seed, i) (default 0)")
    p.add_argument("--generator-seed", type=int, default=0,
                   help="the one generator seed every image is rendered with (default 0)")
    p.add_argument("--shard-size", type=int, default=1000, help="images per shard (default 1000)")
    p.add_argument("--shards", metavar="START:STOP",
                   help="produce only shards START..STOP-1, to split a job across machines (default: all)")
    p.add_argument("--prior", choices=PRIORS, default="artist", help="parameter prior")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def parse_shard_range(text: str, num_shards: int) -> tuple[int, int]:
    """'START:STOP' → (start, stop); an empty side means the first or last shard ('10:', ':10')."""
    start, sep, stop = text.partition(":")
    try:
        if sep:
            return int(start) if start.strip() else 0, int(stop) if stop.strip() else num_shards
    except ValueError:
        pass
    raise DatasetError(f"--shards expects START:STOP (e.g. 0:10), got '{text}'")


def run(args: argparse.Namespace) -> int:
    shards = None
    if args.shards is not None:
        shards = parse_shard_range(args.shards, math.ceil(max(args.n, 0) / max(args.shard_size, 1)))
    manifest = write_dataset(args.output, args.name, args.n, res=args.res, seed=args.generator_seed,
                             sample_seed=args.seed, shard_size=args.shard_size, shards=shards,
                             prior=args.prior, workers=args.workers, progress=not args.quiet)
    state = "complete" if manifest["complete"] else "incomplete: run the other shards, merge, `diffproxy dataset-index`"
    print(f"{args.output}: {manifest['images_written']} of {manifest['num_images']} images in "
          f"{manifest['shards_written']} of {manifest['num_shards']} shards ({state})")
    return 0
