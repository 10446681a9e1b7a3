"""The generator contract: a parameter space and a deterministic, tileable render."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ResolutionError
from ..params import ParamSpace, Params
from ..validation import check_seed

MIN_RES = 8
MAX_RES = 8192


def check_resolution(res: Any) -> int:
    """Return `res` as an int, or raise a clear error for a non-positive or absurd size."""
    if isinstance(res, bool) or not isinstance(res, (int, np.integer)):
        raise ResolutionError(f"resolution must be an integer, got {res!r}")
    if not MIN_RES <= int(res) <= MAX_RES:
        raise ResolutionError(f"resolution {res} is outside [{MIN_RES}, {MAX_RES}]")
    return int(res)


def pixel_centres(res: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) pixel-centre coordinates in [0, 1): x varies along columns, y along rows (row 0 on top)."""
    t = (np.arange(res, dtype=np.float64) + 0.5) / res
    return np.meshgrid(t, t, indexing="xy")


class Generator(ABC):
    """A non-differentiable pattern generator, G(θ) → grayscale image in [0, 1].

    Subclasses set `name`, `space`, `stochastic` (True when a proxy needs the adversarial term) and
    `mask` (True when `image > 0.5` is a binary structure mask, so fidelity also reports IoU) and
    implement `_render` on already validated parameters. The pattern lives on the torus, sizes
    are fractions of the image, and per-tile randomness comes from a hash of the tile index.
    """

    name: str
    space: ParamSpace
    stochastic: bool = False
    mask: bool = False
    description: str = ""

    def render(self, params: Mapping[str, Any] | None = None, res: int = 256, seed: int = 0) -> np.ndarray:
        """Render one image: float32 (res, res) in [0, 1]. Missing parameters take their defaults."""
        p = self.space.validate(params)
        out = self._render(p, check_resolution(res), check_seed(seed))
        return np.clip(np.asarray(out, dtype=np.float32), 0.0, 1.0)

    def render_batch(self, params: Sequence[Mapping[str, Any]], res: int = 256, seed: int = 0) -> np.ndarray:
        """Render many images at once: float32 (B, res, res). Override where batching is faster."""
        res, seed = check_resolution(res), check_seed(seed)
        if not len(params):
            return np.zeros((0, res, res), np.float32)
        return np.stack([self.render(p, res, seed) for p in params])

    @abstractmethod
    def _render(self, params: Params, res: int, seed: int) -> np.ndarray:
        """Render validated parameters; may return any float array of shape (res, res)."""

    def __repr__(self) -> str:
        return f"<generator {self.name}: {len(self.space)} parameters>"
