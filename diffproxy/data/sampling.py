"""Parameter sampling keyed by shard index, so any shard can be produced anywhere, in any order."""

from __future__ import annotations

from ..hashing import hash_u64
from ..params import ParamSpace, Params


def shard_seed(sample_seed: int, index: int) -> int:
    """The sampling seed of shard `index`: a hash of (dataset sampling seed, shard index)."""
    return int(hash_u64(sample_seed, index))


def sample_shard(space: ParamSpace, sample_seed: int, index: int, count: int, prior: str) -> list[Params]:
    """The raw parameters of shard `index`: `count` draws from `prior`, independent of other shards."""
    return space.sample(count, seed=shard_seed(sample_seed, index), prior=prior)
