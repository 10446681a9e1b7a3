"""Proxy inversion: can gradient descent through the proxy find a real image's parameters?

This is the test that matters for the method. For held-out θ*, render the real image, start from
other θ (random restarts drawn from the artist prior, or, with an init search, the best of many
prior draws scored through the proxy, as the optimiser's Stage II does), run Adam on θ through
the frozen proxy with the perceptual loss plus L1, project back into [0, 1] after every step, keep the restart whose
*real* render (integers rounded, as Stage III would) matches best, and compare with θ*: integer,
choice and bool parameters must come back exactly; continuous ones are scored by their error in
normalised units. Parameters fixed by the space (empty artist range) are neither optimised nor
scored.

The *oracle* says how many of the targets are identifiable at all at the proxy's resolution: with
the continuous parameters at their true values, it scans every combination of the discrete ones with
the real generator and the same loss. Where even that scan misses (a count too fine for the pixel
grid, two skews that render alike), no proxy can be expected to do better.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from .. import generators
from ..search import coordinate_descent, run_adam, score_samples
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


def _real_losses(proxy: nn.Module, candidates: np.ndarray, target: Tensor, perceptual: nn.Module | None,
                 target_features: Any = None, batch: int = 64) -> Tensor:
    """The matching loss of the *real* renders of normalised `candidates` [N, P]: shape [N]."""
    gen, device = generators.get(proxy.generator), next(proxy.parameters()).device
    scores = []
    with torch.no_grad():
        for i in range(0, len(candidates), batch):
            real = gen.render_batch(proxy.space.denormalize(candidates[i:i + batch]), proxy.res, seed=proxy.seed)
            scores.append(matching_loss(torch.from_numpy(real).unsqueeze(1).to(device), target.to(device),
                                        perceptual, target_features=target_features).cpu())
    return torch.cat(scores)


def _target_features(proxy: nn.Module, perceptual: nn.Module | None, target: Tensor) -> Any:
    """The target's side of the perceptual loss, computed once per target on the proxy's device."""
    if not hasattr(perceptual, "features"):
        return None
    return perceptual.features(target.to(next(proxy.parameters()).device))


def starting_points(proxy: nn.Module, target: Tensor, perceptual: nn.Module | None, restarts: int, search: int,
                    seed: int, target_features: Any = None, batch: int = 32) -> Tensor:
    """[restarts, P] normalised starts: prior draws, or the `restarts` best of `search` draws by proxy loss.

    Why: the loss of a periodic layout has a minimum at every count whose waves alias with the
    target's, so Adam from a random count mostly stops at a wrong one; scoring many draws first
    (cheap, no gradients) starts it in the right basin.
    """
    device = next(proxy.parameters()).device
    draws = torch.from_numpy(proxy.space.normalize(proxy.space.sample(max(restarts, search), seed=seed))).float()
    if search <= restarts:
        return draws[:restarts].to(device)
    def score(chunk: Tensor) -> Tensor:
        return matching_loss(proxy(chunk.to(device)), target, perceptual, target_features=target_features).cpu()

    with torch.no_grad():
        searched = score_samples(draws, score, batch)
    return draws[torch.from_numpy(searched.top(restarts))].to(device)


def invert(proxy: nn.Module, target: Tensor, perceptual: nn.Module | None, restarts: int = 8, steps: int = 150,
           lr: float = 0.03, seed: int = RESTART_SEED, search: int = 0) -> Tensor:
    """Best-of-`restarts` normalised θ [P] for one target image [1, 1, R, R] (`search`: init-search draws)."""
    device = next(proxy.parameters()).device
    target = target.to(device)
    free = torch.tensor([not s.is_fixed for s in proxy.space], dtype=torch.bool, device=device)
    features = _target_features(proxy, perceptual, target)
    theta = starting_points(proxy, target, perceptual, restarts, search, seed, features).requires_grad_(True)

    def loss() -> dict[str, Tensor]:
        return {"total": matching_loss(proxy(theta), target, perceptual, target_features=features).sum()}

    def hold_fixed() -> None:
        theta.grad[:, ~free] = 0

    # every restart's last θ goes on to the real comparison, not the step of lowest summed proxy loss
    run_adam("invert", [theta], loss, lambda: theta.clamp_(0.0, 1.0), steps, lr, keep_best=False,
             mask_gradients=hold_fixed, kind="proxy")
    theta = theta.detach().cpu()
    return theta[int(_real_losses(proxy, theta.double().numpy(), target, perceptual, features).argmin())]


ORACLE_LIMIT = 4096  # discrete combinations the oracle scans at most (beyond: not run)


def _discrete_grids(space) -> dict[int, np.ndarray]:
    """Column → every normalised value of its artist range, for the free discrete parameters."""
    return {j: s.integer_grid() for j, s in enumerate(space) if s.kind != "float" and not s.is_fixed}


def discrete_oracle(proxy: nn.Module, theta: Tensor, target: Tensor, perceptual: nn.Module | None) -> Tensor | None:
    """θ [P] with the discrete parameters set by an exhaustive real-generator scan (None: too many)."""
    grids = _discrete_grids(proxy.space)
    combinations = int(np.prod([len(g) for g in grids.values()]))
    if not grids or combinations > ORACLE_LIMIT:
        return None
    candidates = theta.double().numpy()[None].repeat(combinations, 0)
    candidates[:, list(grids)] = np.array(list(itertools.product(*grids.values())))
    losses = _real_losses(proxy, candidates, target, perceptual, _target_features(proxy, perceptual, target))
    return torch.from_numpy(candidates[int(losses.argmin())]).float()


def integer_polish(proxy: nn.Module, theta: Tensor, target: Tensor, perceptual: nn.Module | None,
                   sweeps: int = 3) -> Tensor:
    """θ [P] after coordinate descent over each discrete parameter's whole range, real generator.

    The optimiser's polish step (`diffproxy.optimize.scan`) on a single generator: the proxy's
    continuous estimates stay, each count is scanned in turn until a sweep changes nothing.
    """
    x = theta.double().numpy()
    features = _target_features(proxy, perceptual, target)

    def score(candidates: np.ndarray) -> np.ndarray:
        return _real_losses(proxy, candidates, target, perceptual, features)

    grids = _discrete_grids(proxy.space)
    x, _, _ = coordinate_descent(x, [[j] for j in grids], lambda j, _v: grids[j], score, float(score(x[None])[0]),
                                 sweeps)
    return torch.from_numpy(x).float()


def inversion_benchmark(proxy: nn.Module, perceptual: nn.Module | None, n: int = 20, restarts: int = 8,
                        steps: int = 150, lr: float = 0.03, sample_seed: int = HELD_OUT_SEED,
                        search: int = 0, oracle: bool = False, polish: bool = False) -> dict[str, Any]:
    """Invert `n` held-out targets; share of discrete parameters recovered exactly, continuous error.

    With `oracle`, also the share that `discrete_oracle` recovers, and the proxy's share over the
    targets the oracle identifies completely. With `polish`, also the share after `integer_polish`
    of each inversion (proxy for the continuous parameters, real generator for the counts).
    """
    space = proxy.space
    held = held_out_set(proxy.generator, n, proxy.res, proxy.seed, sample_seed)
    found = torch.stack([invert(proxy, held.images[i:i + 1], perceptual, restarts, steps, lr, RESTART_SEED + i,
                                search) for i in range(n)])
    recovered = space.denormalize(found.double().numpy())
    discrete = [s.name for s in space if s.kind != "float" and not s.is_fixed]
    continuous = [s.name for s in space if s.kind == "float" and not s.is_fixed]
    exact = {k: float(np.mean([r[k] == t[k] for r, t in zip(recovered, held.params)])) for k in discrete}
    all_exact = [all(r[k] == t[k] for k in discrete) for r, t in zip(recovered, held.params)]
    idx = [space.index(k) for k in continuous]
    err = (found[:, idx] - held.theta[:, idx]).abs()
    extra: dict[str, Any] = {}
    if polish and discrete:
        polished = space.denormalize(torch.stack([integer_polish(proxy, found[i], held.images[i:i + 1], perceptual)
                                                  for i in range(n)]).double().numpy())
        extra["polished_discrete_exact_share"] = float(np.mean([q[k] == t[k] for q, t in zip(polished, held.params)
                                                                for k in discrete]))
        extra["polished_all_discrete_exact_share"] = float(np.mean([all(q[k] == t[k] for k in discrete)
                                                                    for q, t in zip(polished, held.params)]))
    if oracle and discrete:
        scanned = [discrete_oracle(proxy, held.theta[i], held.images[i:i + 1], perceptual) for i in range(n)]
        if all(o is not None for o in scanned):
            best = space.denormalize(torch.stack(scanned).double().numpy())
            seen = [all(b[k] == t[k] for k in discrete) for b, t in zip(best, held.params)]
            hits = [np.mean([r[k] == t[k] for k in discrete]) for r, t, ok in zip(recovered, held.params, seen) if ok]
            extra.update({"oracle_discrete_exact_share": float(np.mean([b[k] == t[k] for b, t in zip(best, held.params)
                                                                         for k in discrete])),
                          "oracle_identifiable_targets": int(sum(seen)),
                          "discrete_exact_share_on_identifiable": float(np.mean(hits)) if hits else None})
    return {
        "generator": proxy.generator, "n": n, "restarts": restarts, "search": search, "steps": steps, "lr": lr,
        "backbone": getattr(perceptual, "backbone_name", None), "sample_seed": sample_seed,
        "discrete_exact_share": float(np.mean(list(exact.values()))) if exact else None,
        "all_discrete_exact_share": float(np.mean(all_exact)) if discrete else None,
        "discrete_exact_by_param": exact,
        "continuous_mean_abs_error": float(err.mean()) if continuous else None,
        "continuous_error_by_param": {k: float(err[:, j].mean()) for j, k in enumerate(continuous)},
        "discrete_per_target": [{k: [t[k], r[k]] for k in discrete} for r, t in zip(recovered, held.params)],
        **extra,
    }
