"""The generator contract: a parameter space and a deterministic, tileable render."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from ..errors import ParamError, ResolutionError
from ..params import ParamSpace, Params
from ..validation import check_seed
from .torch_params import ParamGroup, TorchValue, as_columns, batch_size, groups, images_per_chunk, merge

MIN_RES = 8
MAX_RES = 8192

#: The precisions `render_torch` renders in.
TORCH_DTYPES = (torch.float32, torch.float64)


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

    # -- the exact differentiable version ------------------------------------------------------
    @property
    def has_torch(self) -> bool:
        """Whether this generator has an exact torch version (`render_torch`)."""
        cls = type(self)
        return (cls._render_torch is not Generator._render_torch
                or cls._render_torch_groups is not Generator._render_torch_groups)

    def render_torch(self, params: Mapping[str, TorchValue] | None = None, res: int = 256, seed: int = 0,
                     device: torch.device | str | None = None, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """The same image as `render`, as a tensor that is differentiable in every continuous
        parameter: (res, res), or (B, res, res) when any parameter is a 1-d tensor.

        Values are raw units (numbers or tensors); discrete parameters are rounded and have no
        gradient. The device is that of the tensors given, else `device`, else the CPU. `dtype` is
        float32, the optimisers' precision; float64 is for gradient checks whose finite differences
        need a step below float32's resolution: every generator but PPTBF (whose float32 result is
        cast) then computes from float64 parameters, with its per-tile random draws still float32.
        """
        res = check_resolution(res)
        if not self.has_torch:
            raise ParamError(f"generator '{self.name}' has no exact torch version")
        if dtype not in TORCH_DTYPES:
            raise ParamError(f"render_torch: dtype must be torch.float32 or torch.float64, got {dtype}")
        params = dict(params or {})
        batch = batch_size(params)
        tensors = [v for v in params.values() if isinstance(v, torch.Tensor)]
        where = torch.device(device) if device is not None else (tensors[0].device if tensors else torch.device("cpu"))
        columns = as_columns(self.space, params, batch or 1, where, dtype)
        out = self._render_torch_groups(list(groups(self.space, columns)), res, check_seed(seed)).to(dtype)
        # In place when no gradient is recorded (clamp's backward needs its input): one image batch less.
        out = out.clamp(0.0, 1.0) if out.requires_grad else out.clamp_(0.0, 1.0)
        return out if batch is not None else out[0]

    def _render_torch_groups(self, parts: list[ParamGroup], res: int, seed: int) -> torch.Tensor:
        """Render every group of a batch: a new (batch, res, res) tensor in batch order (the caller
        clamps it in place). Override this or `_render_torch`; override this where groups can
        share work that does not depend on the counts (scratches rasterise every group's segments
        in one pass), or to render every count set at once with the counts as per-item tensors
        (brick and the tiles: `torch_params.ungroup`, `by_item`)."""
        per_chunk = images_per_chunk(res)
        return merge([(g.index[start:start + per_chunk],
                       self._render_torch(g.discrete, {k: v[start:start + per_chunk] for k, v in g.continuous.items()},
                                          res, seed))
                      for g in parts for start in range(0, len(g.index), per_chunk)])

    def _render_torch(self, discrete: dict[str, int], continuous: dict[str, torch.Tensor], res: int,
                      seed: int) -> torch.Tensor:
        """Render b items that share `discrete` values: (b, res, res), any range (clamped by the
        caller). `continuous` holds one (b,) tensor per continuous parameter, in range."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<generator {self.name}: {len(self.space)} parameters>"
