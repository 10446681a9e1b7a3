"""`ShardDataset`: a dataset folder as a torch `Dataset` of (normalised θ, image) pairs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from ..errors import DatasetError
from ..params import ParamSpace
from .manifest import MANIFEST, read_manifest
from .shard import open_shard


class ShardDataset(Dataset):
    """Item `i` → (θ float32 [P] normalised to [0, 1] by the space, image float32 [1, R, R] in [0, 1]).

    Shards are memory-mapped, so a dataset larger than memory costs only what is read. Every shard
    listed in the manifest is checked on opening (record, dtypes, shapes): a mismatch or a corrupt
    file is a `DatasetError` naming the file, never a silently short dataset.
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        spec, self._records, self.manifest = read_manifest(self.root)
        self._spec = spec
        self.space = ParamSpace.from_json(spec.space)
        if self.space.fingerprint() != spec.fingerprint:
            raise DatasetError(f"'{self.root / MANIFEST}': its space does not match its fingerprint")
        if not self._records:
            raise DatasetError(f"'{self.root / MANIFEST}' lists no complete shards")
        self.generator: str = spec.generator
        self.seed: int = spec.seed
        self.res: int = spec.res
        self._offsets = np.cumsum([0] + [r.count for r in self._records])
        self._arrays = self._open()

    def _open(self) -> list[tuple[np.ndarray, np.ndarray]]:
        # The manifest's shards were verified against their checksums when they were listed.
        return [open_shard(self.root, self._spec, r, verify=False) for r in self._records]

    def __len__(self) -> int:
        return int(self._offsets[-1])

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"index {i} out of range for a dataset of {n} images")
        i %= n
        s = int(np.searchsorted(self._offsets, i, side="right")) - 1
        if self._arrays is None:  # first access in a worker process
            self._arrays = self._open()
        images, params = self._arrays[s]
        j = i - int(self._offsets[s])
        theta = self.space.normalize(np.asarray(params[j], dtype=np.float64)).astype(np.float32)
        image = np.asarray(images[j], dtype=np.float32)[None] / 255.0
        return torch.from_numpy(theta), torch.from_numpy(image)

    def __getstate__(self) -> dict[str, Any]:
        # Memory maps would pickle as full copies; DataLoader workers reopen them instead.
        return {**self.__dict__, "_arrays": None}

    def __repr__(self) -> str:
        return f"<ShardDataset {self.root}: {len(self)} images of {self.generator} at {self.res}², seed {self.seed}>"
