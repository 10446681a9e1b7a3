"""One shard on disk: `shard-NNNNN.images.npy` (uint8 [K, R, R]), `shard-NNNNN.params.npy`
(float32 raw parameters [K, P]) and `shard-NNNNN.json`, its record, written last.

Every file is written under a temporary name and renamed into place, so a shard whose record exists
is complete, and a reader never sees half a file.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..checksum import sha256_file
from ..errors import DatasetError
from ..images import atomic_write_bytes
from .spec import DatasetSpec

RECORD_PATTERN = re.compile(r"shard-(\d+)\.json")


def shard_file_names(index: int) -> tuple[str, str, str]:
    """The three files of shard `index`: images, parameters, record."""
    stem = f"shard-{index:05d}"
    return f"{stem}.images.npy", f"{stem}.params.npy", f"{stem}.json"


@dataclass(frozen=True)
class ShardRecord:
    """What a shard holds: its index, image count, sampling seed and file names (in the folder)."""

    index: int
    count: int
    sample_seed: int
    images: str
    params: str
    images_sha256: str = ""    # of the files' bytes; "" in records written before checksums
    params_sha256: str = ""

    @property
    def record_name(self) -> str:
        return shard_file_names(self.index)[2]

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=1) + "\n").encode())


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from `path`, or a `DatasetError` naming the file."""
    try:
        obj = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"'{path}' does not exist") from None
    except (OSError, ValueError) as e:
        raise DatasetError(f"cannot read '{path}': {e}") from None
    if not isinstance(obj, dict):
        raise DatasetError(f"'{path}' does not hold a JSON object")
    return obj


def write_shard(root: Path, spec: DatasetSpec, index: int, sample_seed: int, images: np.ndarray,
                raw_params: np.ndarray) -> ShardRecord:
    """Write a shard's arrays, then its record (the record's presence marks the shard complete)."""
    names, digests = shard_file_names(index)[:2], []
    for name, array in zip(names, (images, raw_params)):
        buf = io.BytesIO()
        np.save(buf, array, allow_pickle=False)
        atomic_write_bytes(root / name, buf.getbuffer())
        digests.append(hashlib.sha256(buf.getbuffer()).hexdigest())
    record = ShardRecord(index, len(images), sample_seed, *names, *digests)
    write_json(root / record.record_name, {**spec.to_json(), "shard": record.to_json()})
    return record


def read_record(path: Path) -> tuple[DatasetSpec, ShardRecord]:
    """Parse a shard record file into the dataset spec it belongs to and the shard it describes."""
    d = read_json(path)
    spec = DatasetSpec.from_json(d, path)
    try:
        record = ShardRecord(**d["shard"])
    except (KeyError, TypeError) as e:
        raise DatasetError(f"'{path}' has no valid shard entry ({e})") from None
    match = RECORD_PATTERN.fullmatch(path.name)
    if match is None or int(match.group(1)) != record.index or record.index >= spec.num_shards:
        raise DatasetError(f"'{path}' describes shard {record.index}, which does not fit its name or dataset")
    return spec, record


def open_shard(root: Path, spec: DatasetSpec, record: ShardRecord, verify: bool) -> tuple[np.ndarray, np.ndarray]:
    """Memory-map a shard's (images, raw params), checking record, count, dtypes and shapes, and
    with `verify` the files' SHA-256 against the record's. A shard is verified before it enters a
    manifest (`dataset-index`, and a writer resuming beside shards its manifest does not list);
    readers of a manifest do not hash it again (each hash reads every byte of the shard)."""
    record_spec, on_disk = read_record(root / record.record_name)
    spec.check_same(record_spec, root / record.record_name)
    if on_disk != record:
        raise DatasetError(f"'{root / record.record_name}' does not match the manifest's entry for it")
    if record.count != spec.shard_count(record.index):
        raise DatasetError(f"'{root / record.record_name}' holds {record.count} images, its dataset "
                           f"expects {spec.shard_count(record.index)}")
    expected = {record.images: (np.uint8, (record.count, spec.res, spec.res), record.images_sha256),
                record.params: (np.float32, (record.count, len(spec.space)), record.params_sha256)}
    arrays = []
    for name, (dtype, shape, digest) in expected.items():
        path = root / name
        try:
            if verify and digest and sha256_file(path) != digest:
                raise DatasetError(f"shard file '{path}' is corrupt: its SHA-256 differs from the one in "
                                   f"'{record.record_name}' (render the shard again: delete both and rerun)")
            a = np.load(path, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError, EOFError) as e:
            raise DatasetError(f"cannot read shard file '{path}': {e}") from None
        if a.dtype != dtype or a.shape != shape:
            raise DatasetError(f"shard file '{path}' holds {a.dtype} {a.shape}, expected "
                               f"{np.dtype(dtype)} {shape}")
        arrays.append(a)
    return arrays[0], arrays[1]


def scan_records(root: Path) -> dict[int, tuple[DatasetSpec, ShardRecord]]:
    """Every shard record in `root`, by shard index."""
    found = {}
    for path in sorted(root.glob("shard-*.json")):
        spec, record = read_record(path)
        found[record.index] = (spec, record)
    return found
