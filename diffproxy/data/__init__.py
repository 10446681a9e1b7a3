"""Datasets for proxy training: sharded folders on disk and on-the-fly sampling.

`write_dataset` / `index_dataset` need only numpy; the torch readers `ShardDataset` and
`OnlineDataset` are imported on first use, so dataset worker processes start without torch.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from .manifest import index_dataset, read_manifest
from .spec import DatasetSpec
from .writer import write_dataset

_TORCH_READERS = {"ShardDataset": "shard_dataset", "OnlineDataset": "online"}


def __getattr__(name: str) -> Any:
    if name in _TORCH_READERS:
        return getattr(import_module(f"{__name__}.{_TORCH_READERS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["DatasetSpec", "OnlineDataset", "ShardDataset", "index_dataset", "read_manifest", "write_dataset"]
