"""`OnlineDataset`: (θ, image) pairs sampled and rendered on the fly, forever, with no disk."""

from __future__ import annotations

import itertools
from typing import Iterator

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from .. import generators
from ..errors import DatasetError
from ..generators import check_resolution
from ..params import PRIORS
from .sampling import sample_shard

CHUNK = 16
"""Parameters sampled (and rendered in one batch) at a time; chunk `c` plays the role of a shard."""


class OnlineDataset(IterableDataset):
    """An endless stream of (θ float32 [P] normalised, image float32 [1, R, R]) from a generator.

    Chunk `c` of the stream is drawn like shard `c` of a dataset with the same seeds, so the stream
    is reproducible; DataLoader worker `w` of `n` takes chunks w, w + n, ... so workers never repeat
    each other.
    """

    def __init__(self, generator: str, res: int, seed: int = 0, prior: str = "artist",
                 sample_seed: int = 0) -> None:
        self._gen = generators.get(generator)
        if prior not in PRIORS:
            raise DatasetError(f"prior must be one of {PRIORS}, got '{prior}'")
        self.generator: str = self._gen.name
        self.space = self._gen.space
        self.res: int = check_resolution(res)
        self.seed: int = int(seed)
        self.prior = prior
        self.sample_seed = int(sample_seed)

    def __iter__(self) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        info = get_worker_info()
        first, step = (info.id, info.num_workers) if info is not None else (0, 1)
        for chunk in itertools.count(first, step):
            params = sample_shard(self.space, self.sample_seed, chunk, CHUNK, self.prior)
            images = self._gen.render_batch(params, self.res, self.seed)
            thetas = self.space.normalize(params).astype(np.float32)
            for theta, image in zip(thetas, images):
                yield torch.from_numpy(theta), torch.from_numpy(image[None].copy())
