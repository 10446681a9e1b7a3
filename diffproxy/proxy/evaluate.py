"""Fidelity of a proxy against its real generator on held-out parameters: mean L1, SSIM, a grid,
and for mask generators the IoU of the binary masks.

Held-out θ are drawn from the artist prior with their own sampling seed (training batches and
dataset shards use 64-bit hashes of their sampling seed and index, which meet it with
probability ~2⁻⁶⁴), and rendered with the generator seed the proxy was trained on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from torch import Tensor

from .. import generators
from ..images import grid
from ..params import Params
from .ssim import ssim

HELD_OUT_SEED = 2 ** 40 + 7


@dataclass
class HeldOutSet:
    params: list[Params]
    theta: Tensor   # [N, P] normalised
    images: Tensor  # [N, 1, R, R]
    sample_seed: int


def held_out_set(generator: str, n: int, res: int, seed: int, sample_seed: int = HELD_OUT_SEED) -> HeldOutSet:
    """`n` artist-prior samples of `generator`, rendered at `res` with generator seed `seed`."""
    gen = generators.get(generator)
    params = gen.space.sample(n, seed=sample_seed)
    images = torch.from_numpy(gen.render_batch(params, res, seed=seed)).unsqueeze(1)
    theta = torch.from_numpy(gen.space.normalize(params)).float()
    return HeldOutSet(params, theta, images, sample_seed)


@torch.no_grad()
def predict(model: Callable[[Tensor], Tensor], theta: Tensor, device: torch.device | str = "cpu",
            batch: int = 32) -> Tensor:
    """Run `model` over θ in chunks on `device`; returns CPU images clamped to [0, 1]."""
    outs = [model(theta[i:i + batch].to(device)).clamp(0, 1).float().cpu() for i in range(0, len(theta), batch)]
    return torch.cat(outs)


def fidelity(fake: Tensor, real: Tensor) -> dict[str, float]:
    """Mean L1 and SSIM (and their spread) of proxy images against real ones."""
    l1 = (fake - real).abs().mean(dim=(1, 2, 3))
    s = ssim(fake.double(), real.double())
    return {"l1": float(l1.mean()), "ssim": float(s.mean()), "l1_std": float(l1.std()) if len(l1) > 1 else 0.0,
            "ssim_std": float(s.std()) if len(s) > 1 else 0.0, "n": len(l1)}


def mask_iou(a: Tensor, b: Tensor) -> Tensor:
    """Per-sample IoU [B] of the binary masks `a > 0.5` and `b > 0.5` ([B, ...]); 1 where both are empty."""
    a, b = (a > 0.5).flatten(1), (b > 0.5).flatten(1)
    union = (a | b).sum(1).float()
    inter = (a & b).sum(1).float()
    return torch.where(union > 0, inter / union.clamp(min=1.0), torch.ones_like(union))


def comparison_grid(real: Tensor, fake: Tensor, pairs: int = 16, per_row: int = 4) -> np.ndarray:
    """real | proxy pairs side by side, `per_row` pairs to a row, as an RGB array for `save_png`."""
    k = min(pairs, len(real))
    ims = [im for r, f in zip(real[:k, 0].numpy(), fake[:k, 0].numpy()) for im in (r, f)]
    return grid(ims, cols=2 * per_row)


def evaluate_proxy(proxy: torch.nn.Module, n: int = 256, sample_seed: int = HELD_OUT_SEED) -> tuple[dict, np.ndarray]:
    """Fidelity figures of a loaded proxy on `n` held-out samples, and its comparison grid."""
    held = held_out_set(proxy.generator, n, proxy.res, proxy.seed, sample_seed)
    fake = predict(proxy, held.theta, next(proxy.parameters()).device)
    figures = {"generator": proxy.generator, "sample_seed": sample_seed, "res": proxy.res,
               "backbone": proxy.card.get("backbone"), **fidelity(fake, held.images)}
    if generators.get(proxy.generator).mask:
        figures["iou"] = float(mask_iou(fake, held.images).mean())
    return figures, comparison_grid(held.images, fake)
