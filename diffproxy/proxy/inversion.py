"""Proxy inversion: can gradient descent through the proxy find a real image's parameters?

This is the test that matters for the method. For held-out θ*, render the real image, start from
other θ (random restarts drawn from the artist prior), run Adam on θ through the frozen proxy with
the perceptual loss plus L1, project back into [0, 1] after every step, keep the restart whose
*real* render (integers rounded, as Stage III would) matches best, and compare with θ*: integer,
choice and bool parameters must come back exactly; continuous ones are scored by their error in
normalised units. Parameters fixed by the space (empty artist range) are neither optimised nor
scored.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from .. import generators
from .evaluate import HELD_OUT_SEED, held_out_set

RESTART_SEED = 2 ** 41 + 3  # also disjoint from training seeds, and from the held-out targets


def matching_loss(image: Tensor, target: Tensor, perceptual: nn.Module | None, feature_weight: float = 10.0,
                  style_weight: float = 1.0, target_features: Any = None) -> Tensor:
    """Per-sample L1 + feature + style loss against a target of batch 1 (broadcast): shape [B].

    `target_features` (from `PerceptualLoss.features(target)`) saves recomputing the target's side.
    """
    loss = (image - target).abs().mean(dim=(1, 2, 3))
    if perceptual is not None:
        p = perceptual(image, target if target_features is None else target_features, reduction="none")
        loss = loss + feature_weight * p["feature"] + style_weight * p["style"]
    return loss


def invert(proxy: nn.Module, target: Tensor, perceptual: nn.Module | None, restarts: int = 8, steps: int = 150,
           lr: float = 0.03, seed: int = RESTART_SEED) -> Tensor:
    """Best-of-`restarts` normalised θ [P] for one target image [1, 1, R, R]."""
    space, gen = proxy.space, generators.get(proxy.generator)
    device = next(proxy.parameters()).device
    target = target.to(device)
    free = torch.tensor([not s.is_fixed for s in space], dtype=torch.bool, device=device)
    theta = torch.from_numpy(space.normalize(space.sample(restarts, seed=seed))).float().to(device).requires_grad_(True)
    opt = torch.optim.Adam([theta], lr=lr)
    features = perceptual.features(target) if hasattr(perceptual, "features") else None
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        matching_loss(proxy(theta), target, perceptual, target_features=features).sum().backward()
        theta.grad[:, ~free] = 0
        opt.step()
        with torch.no_grad():
            theta.clamp_(0.0, 1.0)
    theta = theta.detach().cpu()
    real = torch.from_numpy(gen.render_batch(space.denormalize(theta.double().numpy()), proxy.res,
                                             seed=proxy.seed)).unsqueeze(1).to(device)
    with torch.no_grad():
        best = int(matching_loss(real, target, perceptual, target_features=features).argmin())
    return theta[best]


def inversion_benchmark(proxy: nn.Module, perceptual: nn.Module | None, n: int = 20, restarts: int = 8,
                        steps: int = 150, lr: float = 0.03, sample_seed: int = HELD_OUT_SEED) -> dict[str, Any]:
    """Invert `n` held-out targets; share of discrete parameters recovered exactly, continuous error."""
    space = proxy.space
    held = held_out_set(proxy.generator, n, proxy.res, proxy.seed, sample_seed)
    found = torch.stack([invert(proxy, held.images[i:i + 1], perceptual, restarts, steps, lr, RESTART_SEED + i)
                         for i in range(n)])
    recovered = space.denormalize(found.double().numpy())
    discrete = [s.name for s in space if s.kind != "float" and not s.is_fixed]
    continuous = [s.name for s in space if s.kind == "float" and not s.is_fixed]
    exact = {k: float(np.mean([r[k] == t[k] for r, t in zip(recovered, held.params)])) for k in discrete}
    all_exact = [all(r[k] == t[k] for k in discrete) for r, t in zip(recovered, held.params)]
    idx = [space.index(k) for k in continuous]
    err = (found[:, idx] - held.theta[:, idx]).abs()
    return {
        "generator": proxy.generator, "n": n, "restarts": restarts, "steps": steps, "lr": lr,
        "backbone": getattr(perceptual, "backbone_name", None), "sample_seed": sample_seed,
        "discrete_exact_share": float(np.mean(list(exact.values()))) if exact else None,
        "all_discrete_exact_share": float(np.mean(all_exact)) if discrete else None,
        "discrete_exact_by_param": exact,
        "continuous_mean_abs_error": float(err.mean()) if continuous else None,
        "continuous_error_by_param": {k: float(err[:, j].mean()) for j, k in enumerate(continuous)},
    }
