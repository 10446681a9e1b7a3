"""What identifies a dataset: generator, parameter space, resolution, seeds, shard layout, prior.

Every shard record and the manifest carry this spec; two folders can be merged exactly when their
specs are equal, and a run into a folder holding another spec is refused.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from ..errors import DatasetError
from ..generators import Generator

FORMAT = "diffproxy-dataset/1"


@dataclass(frozen=True)
class DatasetSpec:
    """The identity of a dataset.

    `seed` is the one generator seed every image is rendered with (a proxy learns θ → image for
    that seed); `sample_seed` seeds parameter sampling, shard `i` drawing from
    `sampling.shard_seed(sample_seed, i)`. `space` is the generator's `ParamSpace.to_json()`; it
    holds the priors too, since they decide the samples.
    """

    generator: str
    fingerprint: str
    space: list[dict[str, Any]]
    res: int
    seed: int
    sample_seed: int
    shard_size: int
    num_images: int
    prior: str

    @classmethod
    def for_generator(cls, gen: Generator, res: int, seed: int, sample_seed: int, shard_size: int,
                      num_images: int, prior: str) -> "DatasetSpec":
        return cls(gen.name, gen.space.fingerprint(), gen.space.to_json(), res, seed, sample_seed,
                   shard_size, num_images, prior)

    @property
    def num_shards(self) -> int:
        return math.ceil(self.num_images / self.shard_size)

    def shard_count(self, index: int) -> int:
        """Images in shard `index` (the last one may be short)."""
        return min(self.shard_size, self.num_images - index * self.shard_size)

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, **asdict(self)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any], where: Path) -> "DatasetSpec":
        """Parse the spec fields of a manifest or shard record; `where` names the file in errors."""
        if d.get("format") != FORMAT:
            raise DatasetError(f"'{where}' is not a {FORMAT} file (format {d.get('format')!r})")
        try:
            return cls(**{f.name: d[f.name] for f in fields(cls)})
        except (KeyError, TypeError) as e:
            raise DatasetError(f"'{where}' is missing dataset field {e}") from None

    def check_same(self, other: "DatasetSpec", where: Path) -> None:
        """Raise a `DatasetError` naming `where` and the first field in which `other` differs."""
        for f in fields(self):
            ours, theirs = getattr(self, f.name), getattr(other, f.name)
            if ours != theirs:
                shown = "differs" if f.name == "space" else f"is {theirs!r}, not {ours!r}"
                raise DatasetError(f"'{where}' belongs to another dataset: its {f.name} {shown}")
