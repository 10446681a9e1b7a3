"""`manifest.json`: a dataset folder's table of contents, always derivable from its shard records.

The manifest holds the dataset spec, the complete shards (index, count, sampling seed, files) and
the counts. Writers rewrite it after every shard; `index_dataset` rebuilds it from the shard
records alone, which is how folders produced on several machines are merged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

from ..errors import DatasetError
from .shard import ShardRecord, open_shard, read_json, scan_records, write_json
from .spec import DatasetSpec

MANIFEST = "manifest.json"


def manifest_json(spec: DatasetSpec, records: Iterable[ShardRecord]) -> dict[str, Any]:
    records = sorted(records, key=lambda r: r.index)
    written = sum(r.count for r in records)
    return {
        **spec.to_json(),
        "num_shards": spec.num_shards,
        "shards_written": len(records),
        "images_written": written,
        "complete": written == spec.num_images,
        "shards": [r.to_json() for r in records],
    }


def write_manifest(root: Path, spec: DatasetSpec, records: Iterable[ShardRecord]) -> dict[str, Any]:
    manifest = manifest_json(spec, records)
    write_json(root / MANIFEST, manifest)
    return manifest


def read_manifest(root: Path) -> tuple[DatasetSpec, list[ShardRecord], dict[str, Any]]:
    """The spec, shard entries and raw JSON of `root`'s manifest; `DatasetError` naming the file."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise DatasetError(f"'{path}' does not exist: not a dataset folder (if it holds shard files, "
                           f"`diffproxy dataset-index {root}` rebuilds it)")
    manifest = read_json(path)
    spec = DatasetSpec.from_json(manifest, path)
    try:
        records = [ShardRecord(**r) for r in manifest["shards"]]
    except (KeyError, TypeError) as e:
        raise DatasetError(f"'{path}' has no valid shard list ({e})") from None
    return spec, records, manifest


def index_dataset(root: Path) -> dict[str, Any]:
    """Rebuild `root`'s manifest from its shard records, checking they all belong to one dataset
    and that every shard's files are readable and of the recorded shape."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"dataset folder '{root}' does not exist")
    from .folder import open_dataset_folder

    with open_dataset_folder(root):
        found = scan_records(root)
        if not found:
            raise DatasetError(f"'{root}' holds no shard records (shard-NNNNN.json)")
        spec = found[min(found)][0]
        for other, record in found.values():
            spec.check_same(other, root / record.record_name)
            open_shard(root, spec, record, verify=True)
        return write_manifest(root, spec, (r for _, r in found.values()))
