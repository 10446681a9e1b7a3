"""Parameters for the exact differentiable generators: numbers or tensors in raw units, batched.

`render_torch` accepts, per parameter, a Python number, a 0-d tensor or a 1-d tensor (a batch).
Continuous parameters stay tensors so gradients reach them; discrete ones (int, bool, choice) are
rounded to Python ints, because a count changes the pattern's topology and has no gradient. A
batch is split into groups that share every discrete value, so each group is one vectorised
render with fixed tile counts.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Iterator, Mapping, Sequence, TypeVar

import numpy as np
import torch

from ..errors import ParamError
from ..params import ParamSpace

TorchValue = float | int | bool | torch.Tensor

# Continuous values may sit this far outside their range (float32 steps of an optimiser that clamps).
RANGE_TOLERANCE = 1e-5

#: Per-pixel tables that depend on the counts only are kept up to this resolution, 16 per function.
CACHED_TABLE_RES = 1024

#: Pixels per chunk of a torch render (two 256² images, at least one image): a group is rendered
#: `_render_torch` call by call in chunks of this many pixels' items, and the generators that render
#: every group at once (brick, the tiles) compose their per-pixel work in chunks of this size
#: (`compose_in_chunks`), so that a chunk's per-pixel temporaries (512 KiB each) stay in cache.
RENDER_CHUNK_PIXELS = 1 << 17

T = TypeVar("T")


def cached_by_counts(build: Callable[..., T]) -> Callable[..., T]:
    """Keep the last 16 results of `build(res, *counts, device)`, a per-pixel table that depends
    on the counts only, for res ≤ CACHED_TABLE_RES: an optimiser that holds the counts renders
    the same tables every step, and building them costs as much as the render that uses them."""
    cached = functools.lru_cache(maxsize=16)(build)

    @functools.wraps(build)
    def table(res: int, *counts_and_device):
        return (cached if res <= CACHED_TABLE_RES else build)(res, *counts_and_device)
    return table


def tensors_by_counts(draw: Callable[..., Any]) -> Callable[..., Any]:
    """The torch twin of `draw(*counts)`, whose numpy arrays (alone, in a tuple, a mapping or a
    dataclass) depend on the counts and the seed only: `twin(*counts, device)` gives the same
    structure as float32 (int32 for integer arrays) tensors on `device`, kept for the last 64
    counts, because hashing costs a sizeable part of a 256² render and an optimiser that holds the
    counts asks for the same draws every step. Mappings come back read-only: they are shared."""

    @functools.lru_cache(maxsize=64)
    def twin(*counts_and_device):
        *counts, device = counts_and_device
        return _on_device(draw(*counts), device)
    twin.__name__ = twin.__qualname__ = f"{draw.__name__}_torch"
    twin.__doc__ = f"`{draw.__name__}(*counts)` as tensors on the last argument, a device, kept per counts."
    return twin


def _on_device(value: Any, device: torch.device) -> Any:
    """`value`'s numpy arrays as tensors on `device` (float32, or int32 for integers), same structure."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(value).to(device, torch.float32 if value.dtype.kind == "f" else torch.int32)
    if isinstance(value, Mapping):
        return MappingProxyType({key: _on_device(v, device) for key, v in value.items()})
    if isinstance(value, tuple):
        return tuple(_on_device(v, device) for v in value)
    if dataclasses.is_dataclass(value):
        return dataclasses.replace(value, **{f.name: _on_device(getattr(value, f.name), device)
                                             for f in dataclasses.fields(value)})
    raise TypeError(f"tensors_by_counts: cannot move a {type(value).__name__} to a device")


@dataclass(frozen=True)
class ParamGroup:
    """The batch items that share one set of discrete values.

    `index` holds their positions in the batch; `discrete` their shared values (Python ints; bools
    as 0/1); `continuous` one tensor of shape (len(index),) per continuous parameter, float32
    unless `render_torch` was asked for float64.
    """

    index: torch.Tensor
    discrete: dict[str, int]
    continuous: dict[str, torch.Tensor]


def batch_size(params: Mapping[str, TorchValue]) -> int | None:
    """The batch size of the 1-d tensors among `params` (None when every value is a scalar)."""
    sizes = {int(v.shape[0]) for v in params.values() if isinstance(v, torch.Tensor) and v.dim() == 1}
    if len(sizes) > 1:
        raise ParamError(f"batched parameters have different lengths {sorted(sizes)}")
    for name, v in params.items():
        if isinstance(v, torch.Tensor) and v.dim() > 1:
            raise ParamError(f"parameter '{name}': expected a number, a 0-d or a 1-d tensor, got shape "
                             f"{tuple(v.shape)}")
    return sizes.pop() if sizes else None


def as_columns(space: ParamSpace, params: Mapping[str, TorchValue] | None, batch: int,
               device: torch.device, dtype: torch.dtype = torch.float32) -> dict[str, torch.Tensor]:
    """Every parameter of `space` as a `dtype` tensor of shape (batch,) on `device`, in raw units.

    Missing names take their defaults. Unknown names, non-finite values and values outside the
    full range raise a `ParamError` naming the parameter.
    """
    params = dict(params or {})
    unknown = sorted(set(params) - set(space.names))
    if unknown:
        raise ParamError(f"unknown parameter(s) {unknown}; known: {space.names}")
    columns: dict[str, torch.Tensor] = {}
    for spec in space:
        value = params.get(spec.name, spec.default)
        if isinstance(value, torch.Tensor):
            column = value.to(device=device, dtype=dtype).expand(batch)
        else:
            column = torch.full((batch,), float(spec.check(value)), dtype=dtype, device=device)
        plain = column.detach()
        if not bool(torch.isfinite(plain).all()):
            raise ParamError(f"parameter '{spec.name}': value is not finite")
        tol = RANGE_TOLERANCE * max(1.0, float(spec.high - spec.low))
        if bool((plain < spec.low - tol).any() or (plain > spec.high + tol).any()):
            raise ParamError(f"parameter '{spec.name}': {plain.min().item():g}..{plain.max().item():g} is outside "
                             f"its range [{spec.low}, {spec.high}]")
        columns[spec.name] = column
    return columns


def groups(space: ParamSpace, columns: Mapping[str, torch.Tensor]) -> Iterator[ParamGroup]:
    """Split a batch of columns into groups with equal discrete values (in first-seen order)."""
    discrete = [s.name for s in space if s.kind != "float"]
    continuous = [s.name for s in space if s.kind == "float"]
    batch = next(iter(columns.values())).shape[0]
    if discrete:
        keys = torch.stack([columns[n].detach().round() for n in discrete], dim=1).to(torch.int64).cpu()
        rows = [tuple(r) for r in keys.tolist()]
    else:
        rows = [()] * batch
    members: dict[tuple, list[int]] = {}
    for i, row in enumerate(rows):
        members.setdefault(row, []).append(i)
    device = next(iter(columns.values())).device
    clamped = {n: columns[n].clamp(space[n].low, space[n].high) for n in continuous}
    if len(members) == 1:  # one group, the optimiser's case: the columns as they are
        yield ParamGroup(torch.arange(batch, device=device), dict(zip(discrete, next(iter(members)))), clamped)
        return
    for row, items in members.items():
        index = torch.tensor(items, dtype=torch.int64, device=device)
        yield ParamGroup(index, dict(zip(discrete, row)), {n: c.index_select(0, index) for n, c in clamped.items()})


def merge(parts: list[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    """Put (index, images) groups back in batch order as one (batch, res, res) tensor, keeping
    gradients: one stack of the images in batch order, so one new tensor whatever the number of
    groups (on a CPU a fresh tensor's first touch can cost more than the copy)."""
    if len(parts) == 1:
        return parts[0][1]
    by_position = {}
    for index, images in parts:
        by_position.update(zip(index.tolist(), images.unbind(0)))
    return torch.stack([by_position[i] for i in range(len(by_position))])


@dataclass(frozen=True)
class Ungrouped:
    """A batch's groups put back in batch order, for a generator that renders every group in one
    vectorised pass with the counts as per-item tensors (tables padded to the largest counts):
    a group's fixed cost, a few hundred small operations, is most of a 256² render.

    `group` holds each item's position in the list of groups; `discrete` and `continuous` one
    tensor of shape (batch,) per parameter, in the continuous parameters' dtype.
    """

    group: torch.Tensor
    discrete: dict[str, torch.Tensor]
    continuous: dict[str, torch.Tensor]


def ungroup(parts: list[ParamGroup]) -> Ungrouped:
    """The groups of one batch in batch order (gradients kept)."""
    device = parts[0].index.device
    sizes = torch.tensor([len(g.index) for g in parts], device=device)
    group = torch.repeat_interleave(torch.arange(len(parts), device=device), sizes)
    continuous = {k: torch.cat([g.continuous[k] for g in parts]) for k in parts[0].continuous}
    if len(parts) > 1:  # from the groups' order (first-seen) to the batch's
        order = torch.cat([g.index for g in parts])
        inverse = torch.empty_like(order).scatter_(0, order, torch.arange(len(order), device=device))
        group = group.index_select(0, inverse)
        continuous = {k: v.index_select(0, inverse) for k, v in continuous.items()}
    dtype = next(iter(continuous.values())).dtype if continuous else torch.float32
    counts = {k: torch.tensor([float(g.discrete[k]) for g in parts], dtype=dtype, device=device).index_select(0, group)
              for k in parts[0].discrete}
    return Ungrouped(group, counts, continuous)


def by_item(per_group: list[torch.Tensor], group: torch.Tensor) -> torch.Tensor:
    """One table per group (padded to one shape) → each item's, (batch, *shape), by `group`
    (`Ungrouped.group`): a view of the table when there is one group."""
    if len(per_group) == 1:
        return per_group[0].expand(len(group), *per_group[0].shape)
    return torch.stack(per_group).index_select(0, group)


def padded_by_item(per_group: Sequence[Sequence[torch.Tensor]], group: torch.Tensor,
                   fills: Sequence[float]) -> list[torch.Tensor]:
    """Each group's tables (the same list per group, e.g. per-tile or per-row draws) padded at the
    end of every axis to the largest group's shape, table k with `fills[k]`, then each item's by
    `group` (`by_item`): one (batch, *shape) tensor per table. A table already of that shape is
    used as it is (one group: a view, no copy), so the result may share memory with a cached table
    (`tensors_by_counts`): it is read, never written."""
    shapes = [tuple(max(sizes) for sizes in zip(*(g[k].shape for g in per_group))) for k in range(len(fills))]
    padded = [[_padded(g[k], shapes[k], fills[k]) for k in range(len(fills))] for g in per_group]
    return [by_item([g[k] for g in padded], group) for k in range(len(fills))]


def _padded(table: torch.Tensor, shape: tuple[int, ...], fill: float) -> torch.Tensor:
    if table.shape == shape:
        return table
    ends = [size - have for size, have in zip(shape, table.shape)]
    return torch.nn.functional.pad(table, [n for end in reversed(ends) for n in (0, end)], value=fill)


def images_per_chunk(res: int) -> int:
    """Whole images of `res`² in `RENDER_CHUNK_PIXELS` pixels, at least one."""
    return max(1, RENDER_CHUNK_PIXELS // (res * res))


ChunkFn = Callable[[int, slice, torch.Tensor | None], torch.Tensor]


def compose_in_chunks(pixel_rows: int, res: int, like: torch.Tensor, grad: bool, chunk: ChunkFn) -> torch.Tensor:
    """(pixel_rows / res, res, res) images composed `images_per_chunk(res)` whole images at a time
    by `chunk(k, rows, out)`: the k-th chunk's pixel rows (a slice of the b·res), written into
    `out` (a view of one new tensor like `like`) when no gradient is recorded, else returned as a
    new tensor and concatenated. Why: the chunk's temporaries stay in cache, and fresh memory is
    touched once (on this CPU a fresh 256² batch's page faults cost more than the arithmetic)."""
    out = None if grad else like.new_empty(pixel_rows, res)
    pieces = []
    starts = chunk_starts(pixel_rows, res)
    for k, (start, end) in enumerate(zip(starts, starts[1:])):
        rows = slice(start, end)
        piece = chunk(k, rows, None if out is None else out[rows])
        if grad:
            pieces.append(piece)
    return (torch.cat(pieces) if grad else out).view(-1, res, res)


def chunk_starts(pixel_rows: int, res: int) -> list[int]:
    """The first pixel row of each of `compose_in_chunks`'s chunks, and `pixel_rows` after the last."""
    return [*range(0, pixel_rows, res * images_per_chunk(res)), pixel_rows]
