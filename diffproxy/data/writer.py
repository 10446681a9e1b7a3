"""Writing a dataset: shards rendered in parallel, resumable, mergeable across machines.

Shard `i` is a pure function of the dataset spec and `i` (its parameters come from
`sample_shard(sample_seed, i)` and every image uses the spec's one generator seed), so a run may
produce any subset of shards, in any order, on any machine. Complete shards are skipped, files
appear only by atomic rename, and a folder holding another dataset is refused.

The folder is an `OutputFolder` (`output_folder`): one writer at a time (its lock), every file
recorded in its manifest (a shard's files before a worker writes them). Dataset files already there
(a run of before the manifest, or shards copied in from another machine to merge) are the
dataset's own: they are checked against the spec and recorded; any other file is refused.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .. import generators
from ..errors import DatasetError
from ..generators import check_resolution
from ..images import to_uint
from ..params import PRIORS
from ..validation import check_seed
from .folder import open_dataset_folder
from .manifest import MANIFEST, manifest_json, read_manifest, write_manifest
from .sampling import sample_shard, shard_seed
from .shard import ShardRecord, open_shard, scan_records, shard_file_names, write_shard
from .spec import DatasetSpec

RENDER_BATCH = 32
"""Images per `render_batch` call inside a shard: bounds float memory, not results."""


def write_dataset(root: str | Path, generator: str, num_images: int, res: int = 256, seed: int = 0,
                  sample_seed: int = 0, shard_size: int = 1000, shards: tuple[int, int] | None = None,
                  prior: str = "artist", workers: int = 1, progress: bool = True) -> dict[str, Any]:
    """Render the missing shards among `shards` (start, stop; default all) and return the manifest.

    `seed` is the generator seed of every image, `sample_seed` the parameter-sampling seed.
    `workers` > 1 renders whole shards in that many processes.
    """
    gen = generators.get(generator)
    res = check_resolution(res)
    for label, value in (("number of images", num_images), ("shard size", shard_size), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise DatasetError(f"{label} must be a positive integer, got {value!r}")
    if prior not in PRIORS:
        raise DatasetError(f"prior must be one of {PRIORS}, got '{prior}'")
    seed, sample_seed = check_seed(seed, "generator seed"), check_seed(sample_seed, "sampling seed")
    spec = DatasetSpec.for_generator(gen, res, seed, sample_seed, shard_size, num_images, prior)
    start, stop = shards if shards is not None else (0, spec.num_shards)
    if not 0 <= start < stop <= spec.num_shards:
        raise DatasetError(f"shard range {start}:{stop} is empty or outside the dataset's 0:{spec.num_shards} "
                           f"({num_images} images in shards of {shard_size})")

    with open_dataset_folder(root) as folder:
        root = folder.path
        done = _complete_shards(root, spec)
        _remove_stale_temporaries(root)
        write_manifest(root, spec, done.values())  # claims the folder for this dataset before any work
        todo = [i for i in range(start, stop) if i not in done]
        # Worker processes write without the folder open: their files are recorded here, before they appear.
        folder.record(root / name for i in todo for name in shard_file_names(i))
        wanted = sum(spec.shard_count(i) for i in range(start, stop))
        with tqdm(total=wanted, initial=wanted - sum(spec.shard_count(i) for i in todo), unit="img",
                  desc=f"{generator} dataset", disable=not progress) as bar:
            for record in _render_all(root, spec, todo, workers):
                done[record.index] = record
                write_manifest(root, spec, done.values())
                bar.update(record.count)
    return manifest_json(spec, done.values())


def render_shard(root: Path, spec: DatasetSpec, index: int) -> ShardRecord:
    """Sample, render and write shard `index` of `spec` (what each worker process runs)."""
    gen = generators.get(spec.generator)
    count = spec.shard_count(index)
    params = sample_shard(gen.space, spec.sample_seed, index, count, spec.prior)
    images = np.empty((count, spec.res, spec.res), np.uint8)
    for lo in range(0, count, RENDER_BATCH):
        images[lo:lo + RENDER_BATCH] = to_uint(gen.render_batch(params[lo:lo + RENDER_BATCH], spec.res, spec.seed))
    raw = gen.space.to_array(params).astype(np.float32)
    return write_shard(root, spec, index, shard_seed(spec.sample_seed, index), images, raw)


def _render_job(job: tuple[Path, DatasetSpec, int]) -> ShardRecord:
    return render_shard(*job)


def _render_all(root: Path, spec: DatasetSpec, todo: list[int], workers: int):
    """Yield the records of the shards in `todo` as they complete."""
    if workers == 1 or len(todo) <= 1:
        for index in todo:
            yield render_shard(root, spec, index)
        return
    # spawn: workers start clean (no inherited torch/OpenMP state) and import only numpy code.
    with multiprocessing.get_context("spawn").Pool(min(workers, len(todo))) as pool:
        yield from pool.imap_unordered(_render_job, [(root, spec, i) for i in todo])


def _complete_shards(root: Path, spec: DatasetSpec) -> dict[int, ShardRecord]:
    """The shards already in `root`, after checking the folder holds this very dataset; those its
    manifest does not list yet (copied in, or written by a run killed before its manifest) are
    verified against their checksums before they join it."""
    listed: list[ShardRecord] = []
    if (root / MANIFEST).exists():
        theirs, listed, _ = read_manifest(root)
        spec.check_same(theirs, root / MANIFEST)
    done, listed_set = {}, set(listed)
    for index, (theirs, record) in scan_records(root).items():
        spec.check_same(theirs, root / record.record_name)
        open_shard(root, spec, record, verify=record not in listed_set)
        done[index] = record
    return done


def _remove_stale_temporaries(root: Path) -> None:
    """Delete temporaries a killed run left behind (one writer per folder at a time)."""
    for path in [*root.glob(".shard-*.tmp"), *root.glob(f".{MANIFEST}.*.tmp")]:
        path.unlink(missing_ok=True)
