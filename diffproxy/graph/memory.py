"""Fail early, with the estimate, when a graph evaluation would not fit in memory.

The estimate counts full-resolution 3-channel images in float32: with gradients, every node's
output and the temporaries autograd saves inside it stay alive for the backward pass; without, the
evaluator frees an output once its last consumer has run, so the five maps, a few working images
and the renderer's own remain. The constants are measured on the example graphs (peak RSS, CPU)
and rounded up by about a quarter: 2048² without gradients peaks at 0.9 GiB (estimate 1.1 GiB);
1024² forward + backward with the render at 1.0 GiB (estimate 1.3 GiB for 16 nodes).

`render_estimate_bytes` is the whole `diffproxy render` process (interpreter, evaluator cache,
export), which `render` compares with free memory before it starts; benchmarks/memory_estimates.py
measures it against the peak RSS of real renders.
"""

from __future__ import annotations

import torch

from ..errors import ResolutionError

IMAGES_PER_NODE_WITH_GRAD = 5
WORKING_IMAGES = 24


def estimate_bytes(n_nodes: int, res: int, batch: int = 1, grad: bool = True,
                   dtype: torch.dtype = torch.float32) -> int:
    """Bytes a graph of `n_nodes` needs at `res`² for `batch` parameter sets."""
    image = batch * 3 * res * res * torch.empty((), dtype=dtype).element_size()
    images = WORKING_IMAGES + (IMAGES_PER_NODE_WITH_GRAD * n_nodes if grad else 0)
    return images * image


MAP_BYTES_PER_PIXEL = 12 * 4             # the five maps and the render: 12 float32 channels
TILED_BYTES_PER_PIXEL = 3 * (4 + 8 + 1)  # the tiled render as float32, its float64 rounding copy, uint8
PROCESS_BYTES = 400 << 20                # the interpreter, torch and the project (measured 0.33 GiB at 256²)
CACHE_BYTES = 512 << 20                  # the evaluator's cache of constant images (full at 2048²)
MARGIN = 1.6                             # measured 1024² → 2048²: 405–462 B per added pixel, 288 counted


def render_estimate_bytes(n_nodes: int, res: int, tile_count: int) -> int:
    """Peak bytes of `diffproxy render`: the process, a full evaluator cache, and the larger of the
    evaluation (without gradients) and the export of the maps and the tiled render, with a margin.

    benchmarks/memory_estimates.py measures it against the real peak RSS (docs/RESULTS.md).
    """
    evaluation = estimate_bytes(n_nodes, res, grad=False)
    export = res * res * MAP_BYTES_PER_PIXEL + (tile_count * res) ** 2 * TILED_BYTES_PER_PIXEL
    return PROCESS_BYTES + CACHE_BYTES + int(MARGIN * max(evaluation, export))


def check_render_fits(name: str, n_nodes: int, res: int, tile_count: int, limit: int | None = None) -> int:
    """Refuse (a `ResolutionError` with the estimate) a render that would not fit in free CPU memory."""
    need = render_estimate_bytes(n_nodes, res, tile_count)
    have = limit if limit is not None else available_bytes("cpu")
    if have is not None and need > have:
        raise ResolutionError(f"rendering graph '{name}' at {res}x{res} with a {tile_count}x{tile_count} tiled "
                              f"preview needs about {_gb(need)} (estimate) but only {_gb(have)} is free; "
                              f"lower --res or --tile")
    return need


def available_bytes(device: torch.device | str) -> int | None:
    """Free memory on `device` (GPU: free device memory; CPU: MemAvailable), or None if unknown."""
    device = torch.device(device)
    if device.type == "cuda":
        return int(torch.cuda.mem_get_info(device)[0])
    if device.type == "cpu":
        try:
            with open("/proc/meminfo", encoding="ascii") as f:
                for line in f:
                    if line.startswith("MemAvailable:"):
                        return int(line.split()[1]) * 1024
        except OSError:
            return None
    return None


def check_fits(name: str, n_nodes: int, res: int, batch: int, grad: bool, dtype: torch.dtype,
               device: torch.device | str, limit: int | None = None) -> None:
    """Raise a `ResolutionError` naming the estimate when it exceeds `limit` (default: free memory)."""
    need = estimate_bytes(n_nodes, res, batch, grad, dtype)
    have = limit if limit is not None else available_bytes(device)
    if have is not None and need > have:
        mode = "with gradients" if grad else "without gradients"
        raise ResolutionError(
            f"graph '{name}' at {res}x{res} (batch {batch}, {mode}) needs about {_gb(need)} "
            f"(estimate) but only {_gb(have)} is available on {torch.device(device)}; "
            f"lower the resolution or the batch")


def _gb(n: int) -> str:
    return f"{n / 2**30:.1f} GiB"
