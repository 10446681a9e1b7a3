"""Which offline backbone best recovers pattern parameters by gradient descent through the loss?

No ImageNet weights can be downloaded here, so `load_backbone("auto")` needs an offline fallback.
This experiment chooses it the way the optimiser will use it: for small differentiable pattern
families (soft bricks, soft stripes: continuous counts, widths and a rotation), render targets from
held-out parameters, start Adam from other parameters, descend through feature + style loss of each
candidate backbone, and measure how close the recovered parameters come. Pixel L1 (no backbone)
is reported as a reference, and the ImageNet VGG19 too when its weights are present locally.

Prints one JSON object. Default run: a few minutes on 2 CPU cores.

    python benchmarks/perceptual_fallback.py                    # the committed default run
    python benchmarks/perceptual_fallback.py --targets 12 --starts 3 --candidates vgg19-random-avgpool-seed0,vgg19-random-avgpool-seed1
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor

from diffproxy.perceptual import PerceptualLoss, load_backbone
from diffproxy.perceptual.weights import locate_weights

CANDIDATES = ("vgg19-random-avgpool-seed0", "vgg19-random-maxpool-seed0", "gabor-pyramid")
REFERENCES = ("pixel-l1",)
SOFT_EDGE_PX = 0.5


# ---- differentiable pattern families (raw parameters [B, P] → images [B, 1, R, R]) ----

def _rotated_coordinates(angle_deg: Tensor, res: int) -> tuple[Tensor, Tensor]:
    """Pixel-centre coordinates in [-0.5, 0.5), rotated by a per-sample angle: [B, R, R] each."""
    t = (torch.arange(res, dtype=angle_deg.dtype) + 0.5) / res - 0.5
    y, x = torch.meshgrid(t, t, indexing="ij")
    a = torch.deg2rad(angle_deg)[:, None, None]
    return torch.cos(a) * x + torch.sin(a) * y, -torch.sin(a) * x + torch.cos(a) * y


def _band(distance_px: Tensor, half_width_px: Tensor) -> Tensor:
    """Anti-aliased indicator of distance < half width, one soft pixel wide."""
    return torch.sigmoid((half_width_px - distance_px) / SOFT_EDGE_PX)


def _to_nearest_line(u: Tensor) -> Tensor:
    """Distance to the nearest integer; differentiable in u (the rounding is piecewise constant)."""
    return (u - torch.round(u)).abs()


def soft_bricks(p: Tensor, res: int) -> Tensor:
    """Running-bond bricks: rows, bricks per row, mortar (fraction of a row), rotation (degrees)."""
    rows, cols, mortar, angle = (p[:, i, None, None] for i in range(4))
    x, y = _rotated_coordinates(p[:, 3], res)
    v = y * rows
    u = x * cols + 0.5 * torch.remainder(torch.floor(v), 2.0)
    half = 0.5 * mortar * res / rows
    joints_h = _band(_to_nearest_line(v) * res / rows, half)
    joints_v = _band(_to_nearest_line(u) * res / cols, half)
    return ((1.0 - joints_h) * (1.0 - joints_v))[:, None]


def soft_stripes(p: Tensor, res: int) -> Tensor:
    """Parallel stripes: stripes per image, duty (stripe share of a period), rotation (degrees)."""
    freq, duty = p[:, 0, None, None], p[:, 1, None, None]
    x, _ = _rotated_coordinates(p[:, 2], res)
    return _band(_to_nearest_line(x * freq) * res / freq, 0.5 * duty * res / freq)[:, None]


@dataclass(frozen=True)
class Family:
    render: Callable[[Tensor, int], Tensor]
    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def raw(self, theta: Tensor) -> Tensor:
        low, high = torch.tensor(self.low, dtype=theta.dtype), torch.tensor(self.high, dtype=theta.dtype)
        return low + theta * (high - low)


FAMILIES = {
    "bricks": Family(soft_bricks, ("rows", "bricks_per_row", "mortar", "rotation"),
                     (3.0, 2.0, 0.08, -15.0), (8.0, 6.0, 0.25, 15.0)),
    "stripes": Family(soft_stripes, ("stripes", "duty", "rotation"), (3.0, 0.25, -40.0), (10.0, 0.75, 40.0)),
}


# ---- losses ----

def make_loss(candidate: str, feature_weight: float, style_weight: float) -> tuple[Callable[[Tensor, Tensor], Tensor], str]:
    """(per-sample loss(x, target images) → [B], backbone name) for a candidate."""
    if candidate == "pixel-l1":
        return (lambda x, t: (x - t).abs().mean(dim=(1, 2, 3))), "none"
    loss = PerceptualLoss(load_backbone(candidate))

    def per_sample(x: Tensor, target_features) -> Tensor:
        terms = loss(x, target_features, reduction="none")
        return feature_weight * terms["feature"] + style_weight * terms["style"]

    per_sample.prepare = loss.features  # type: ignore[attr-defined]
    return per_sample, loss.backbone_name


# ---- the experiment ----

def recover(family: Family, loss_fn, targets: Tensor, starts: Tensor, res: int, steps: int, lr: float) -> tuple[Tensor, Tensor]:
    """Adam in normalised space from each start towards its target; returns (θ̂, final loss)."""
    with torch.no_grad():
        images = family.render(family.raw(targets), res)
        prepared = loss_fn.prepare(images) if hasattr(loss_fn, "prepare") else images
    theta = starts.clone().requires_grad_(True)
    opt = torch.optim.Adam([theta], lr=lr)
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        losses = loss_fn(family.render(family.raw(theta), res), prepared)
        losses.sum().backward()
        opt.step()
        with torch.no_grad():
            theta.clamp_(0.0, 1.0)
    with torch.no_grad():
        final = loss_fn(family.render(family.raw(theta), res), prepared)
    return theta.detach(), final


def evaluate(candidate: str, args: argparse.Namespace) -> dict:
    loss_fn, backbone_name = make_loss(candidate, args.feature_weight, args.style_weight)
    out: dict = {"backbone": backbone_name, "families": {}}
    errors_all, success_all, best_all = [], [], []
    t0 = time.perf_counter()
    for f_index, (fname, family) in enumerate(FAMILIES.items()):
        p = len(family.names)
        g_t = torch.Generator().manual_seed(args.seed + 1000 * (f_index + 1))
        g_s = torch.Generator().manual_seed(args.seed + 1000 * (f_index + 1) + 500)
        targets = torch.rand(args.targets, p, generator=g_t, dtype=torch.float64).float()
        starts = torch.rand(args.targets * args.starts, p, generator=g_s, dtype=torch.float64).float()
        repeated = targets.repeat_interleave(args.starts, dim=0)
        tf = time.perf_counter()
        theta, final = recover(family, loss_fn, repeated, starts, args.res, args.steps, args.lr)
        err = (theta - repeated).abs()                                  # [T·S, P], normalised units
        ok = err.max(dim=1).values < args.tolerance
        best = final.view(args.targets, args.starts).argmin(dim=1)      # the restart the loss prefers
        best_ok = ok.view(args.targets, args.starts).gather(1, best[:, None])[:, 0]
        out["families"][fname] = {
            "mean_param_error": round(float(err.mean()), 4),
            "param_error": {n: round(float(err[:, i].mean()), 4) for i, n in enumerate(family.names)},
            "success_rate": round(float(ok.float().mean()), 3),
            "best_of_starts_success_rate": round(float(best_ok.float().mean()), 3),
            "seconds": round(time.perf_counter() - tf, 1),
        }
        errors_all.append(err.mean(dim=1))
        success_all.append(ok.float())
        best_all.append(best_ok.float())
        print(f"{candidate:>28} {fname:>8}: {out['families'][fname]}", file=sys.stderr)
    out["mean_param_error"] = round(float(torch.cat(errors_all).mean()), 4)
    out["success_rate"] = round(float(torch.cat(success_all).mean()), 3)
    out["best_of_starts_success_rate"] = round(float(torch.cat(best_all).mean()), 3)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--candidates", default=",".join(CANDIDATES), help="comma-separated fallback backbone names")
    ap.add_argument("--targets", type=int, default=5, help="held-out targets per family")
    ap.add_argument("--starts", type=int, default=2, help="starting points per target")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--lr", type=float, default=0.02, help="Adam step in normalised parameter units")
    ap.add_argument("--res", type=int, default=64)
    ap.add_argument("--feature-weight", type=float, default=1.0)
    ap.add_argument("--style-weight", type=float, default=1.0)
    ap.add_argument("--tolerance", type=float, default=0.05, help="success: every parameter within this share of its range")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    candidates = [c for c in args.candidates.split(",") if c]
    references = list(REFERENCES) + (["vgg19-imagenet"] if locate_weights() else [])
    t0 = time.perf_counter()
    results = {c: evaluate(c, args) for c in candidates + references}
    ranked = sorted(candidates, key=lambda c: (-results[c]["success_rate"], results[c]["mean_param_error"]))
    report = {
        "benchmark": "perceptual_fallback",
        "config": {k: v for k, v in vars(args).items() if k != "candidates"} | {
            "families": {n: dict(zip(f.names, zip(f.low, f.high))) for n, f in FAMILIES.items()},
            "torch": torch.__version__, "device": "cpu"},
        "results": results,
        "ranking": ranked,
        "winner": ranked[0],
        "seconds": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(report, indent=1))
    return report


if __name__ == "__main__":
    main()
