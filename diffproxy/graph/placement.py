"""How a generator's pattern is laid on the map: a quarter turn and an integer repeat.

Generators make square patterns on the torus with a fixed orientation (bricks run along x, stripes
are counted down y) and sizes that are fractions of the image. A photo may show the same pattern
standing upright or smaller than any count reaches. A quarter turn of a square tileable image and
a `repeat`×`repeat` tiling of it both keep the map tileable, so the optimiser can search them next
to the counts without leaving the procedural model. They apply to every generator mode alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Mapping

import torch

from ..errors import GraphError
from .resample import resample_wrap

Rotation = Literal[0, 90]
ROTATIONS: tuple[Rotation, ...] = (0, 90)
MAX_REPEAT = 8


@dataclass(frozen=True)
class Placement:
    """A generator node's `placement` field: `rotate` degrees (0 or 90, counter-clockwise) and
    `repeat` copies of the pattern along each axis (the pattern shrinks by that factor)."""

    rotate: Rotation = 0
    repeat: int = 1

    @property
    def is_identity(self) -> bool:
        return self.rotate == 0 and self.repeat == 1

    def to_json(self) -> dict[str, int]:
        return {"rotate": self.rotate, "repeat": self.repeat}

    @classmethod
    def from_json(cls, doc: Mapping[str, Any] | None, where: str) -> "Placement":
        """Read a `placement` object, or raise a `GraphError` naming `where` and the bad field."""
        doc = dict(doc or {})
        unknown = sorted(set(doc) - {"rotate", "repeat"})
        if unknown:
            raise GraphError(f"{where}: unknown placement field(s) {unknown} (known: rotate, repeat)")
        rotate, repeat = doc.get("rotate", 0), doc.get("repeat", 1)
        if isinstance(rotate, bool) or rotate not in ROTATIONS:
            raise GraphError(f"{where}: placement.rotate must be one of {list(ROTATIONS)}, got {rotate!r}")
        if isinstance(repeat, bool) or not isinstance(repeat, int) or not 1 <= repeat <= MAX_REPEAT:
            raise GraphError(f"{where}: placement.repeat must be an integer in [1, {MAX_REPEAT}], got {repeat!r}")
        return cls(rotate, repeat)


def place(img: torch.Tensor, placement: Placement) -> torch.Tensor:
    """Apply a placement to images [B, C, R, R]: repeat, then turn; the size is unchanged.

    The repeat tiles the image and box-averages it back to R² (exact area sampling, so a finer
    pattern is anti-aliased like a generator's own edges); gradients pass through both steps.
    """
    if placement.repeat > 1:
        img = resample_wrap(img.repeat(1, 1, placement.repeat, placement.repeat), img.shape[-1])
    if placement.rotate:
        img = torch.rot90(img, 1, dims=(-2, -1))
    return img


def placement_candidates(repeats: tuple[int, ...] = (1, 2)) -> list[Placement]:
    """The placements a search tries: every rotation with every repeat in `repeats`."""
    return [Placement(r, k) for k in repeats for r in ROTATIONS]
