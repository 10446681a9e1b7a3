"""`diffproxy dataset-index`: rebuild a dataset folder's manifest from its shard files."""

from __future__ import annotations

import argparse

from ..data import index_dataset

NAME = "dataset-index"
HELP = "rebuild a dataset's manifest.json from its shard files (after copying shards together)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="dataset folder holding shard-NNNNN.{json,images.npy,params.npy}")


def run(args: argparse.Namespace) -> int:
    manifest = index_dataset(args.folder)
    missing = manifest["num_shards"] - manifest["shards_written"]
    state = "complete" if manifest["complete"] else f"{missing} shards missing"
    print(f"{args.folder}: indexed {manifest['images_written']} of {manifest['num_images']} images in "
          f"{manifest['shards_written']} shards ({state})")
    return 0
