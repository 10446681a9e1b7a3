"""Training batches addressed by step number, so a resumed run sees exactly the batches it would have.

Both sources are stateless: batch `step` of rank `rank` is a pure function of (step, rank), which
is what makes resume exact and lets every DistributedDataParallel rank draw its own share.
Online batch (step, rank) is drawn like shard step·world + rank of a dataset with the same
sampling seed (`diffproxy.data.sampling`), so online and on-disk data come from the same stream.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch
from torch import Tensor

from .. import generators
from ..data.sampling import sample_shard, shard_seed
from ..errors import DatasetError
from ..params import ParamSpace


class TrainingBatches(Protocol):
    generator: str
    space: ParamSpace
    seed: int
    res: int

    def batch(self, step: int, size: int, rank: int = 0, world: int = 1) -> tuple[Tensor, Tensor]:
        """(θ normalised [B, P], image [B, 1, res, res] in [0, 1])."""

    def identity(self) -> dict[str, Any]:
        """What to record in the run directory about where the data came from."""


class OnlineBatches:
    """Parameters drawn from the artist prior and rendered on the fly (no disk)."""

    def __init__(self, generator: str, res: int, seed: int = 0, prior: str = "artist", sample_seed: int = 0) -> None:
        self.gen = generators.get(generator)
        self.generator, self.space, self.seed, self.res = self.gen.name, self.gen.space, int(seed), int(res)
        self.prior, self.sample_seed = prior, int(sample_seed)

    def batch(self, step: int, size: int, rank: int = 0, world: int = 1) -> tuple[Tensor, Tensor]:
        params = sample_shard(self.space, self.sample_seed, step * world + rank, size, self.prior)
        images = self.gen.render_batch(params, self.res, seed=self.seed)
        theta = torch.from_numpy(self.space.normalize(params)).float()
        return theta, torch.from_numpy(images).unsqueeze(1)

    def identity(self) -> dict[str, Any]:
        return {"kind": "online", "prior": self.prior, "sample_seed": self.sample_seed}


class ShardBatches:
    """Batches of a map-style dataset (`diffproxy.data.ShardDataset`), reshuffled every epoch.

    Global sample k of the run is item perm_e[k mod N] with e = k // N and perm_e a permutation
    seeded by (shuffle_seed, e).
    """

    def __init__(self, dataset: Any, shuffle_seed: int = 0) -> None:
        self.dataset = dataset
        self.generator, self.space, self.seed, self.res = dataset.generator, dataset.space, dataset.seed, dataset.res
        self.shuffle_seed = int(shuffle_seed)
        self._perm: tuple[int, Tensor] | None = None

    def _permutation(self, epoch: int) -> Tensor:
        if self._perm is None or self._perm[0] != epoch:
            g = torch.Generator().manual_seed(shard_seed(self.shuffle_seed, epoch) & (2 ** 63 - 1))
            self._perm = (epoch, torch.randperm(len(self.dataset), generator=g))
        return self._perm[1]

    def batch(self, step: int, size: int, rank: int = 0, world: int = 1) -> tuple[Tensor, Tensor]:
        n = len(self.dataset)
        first = (step * world + rank) * size
        items = [self.dataset[int(self._permutation(k // n)[k % n])] for k in range(first, first + size)]
        return torch.stack([t for t, _ in items]).float(), torch.stack([im for _, im in items]).float()

    def identity(self) -> dict[str, Any]:
        manifest = getattr(self.dataset, "manifest", {}) or {}
        return {"kind": "shards", "dir": str(self.dataset.root), "size": len(self.dataset),
                "shuffle_seed": self.shuffle_seed, "manifest_fingerprint": manifest.get("fingerprint")}


def open_batches(data: str, generator: str, res: int, seed: int = 0, sample_seed: int = 0) -> TrainingBatches:
    """`online` or a shard directory, checked against the registered generator `generator`."""
    gen = generators.get(generator)
    if data == "online":
        return OnlineBatches(generator, res, seed=seed, sample_seed=sample_seed)
    from ..data import ShardDataset

    dataset = ShardDataset(data)
    if dataset.generator != gen.name:
        raise DatasetError(f"dataset '{data}' holds generator '{dataset.generator}', not '{gen.name}'")
    if dataset.space.fingerprint() != gen.space.fingerprint():
        raise DatasetError(f"dataset '{data}' was made with another parameter space of '{gen.name}' "
                           f"(fingerprint {dataset.space.fingerprint()} ≠ {gen.space.fingerprint()}); regenerate it")
    return ShardBatches(dataset, shuffle_seed=sample_seed)
