"""Mask fitting with a PPTBF: the proxy and the exact PPTBF against CMA-ES and Powell on the real one.

    .venv/bin/python benchmarks/mask_fitting.py [--n 10] [--only 0,3] [--res 128] [--budget 120]
        [--clock cpu] [--exact-batch 16] [--methods proxy,cmaes,powell,exact] [--masks a.png b.png] [--no-photo]
        [--out out/mask_fitting]
    .venv/bin/python benchmarks/mask_fitting.py --merge part1.json part2.json [--out folder]

Targets: `--n` masks rendered by the real PPTBF at `--res`² from held-out artist-prior parameters
(fixed sampling seed, generator seed 0; `--only` keeps those of the given indices, so that a run
can be split over processes), the bundled brick photo segmented by Otsu's threshold
(bricks = foreground) unless `--no-photo`, and any `--masks` files. Every method gets the same
time budget, seed, backbone and loss; `--clock cpu` (the default) counts the budget and every
time in the process's CPU seconds (one thread), so that the load of a shared machine does not
decide the comparison, `--clock wall` in wall seconds. Prints JSON: per target and averaged, each method's final
real loss, IoU, coverage error, seconds and real evaluations, and for `proxy` and `exact` the
speed-up "CMA-ES seconds / seconds the method needed to reach CMA-ES's final loss" (null where it
never did; Hu et al. report 40×). The proxy and exact methods' real losses are known only where
they render (the proxy's best init candidates, every `real_every` Adam steps, the end), so their
time to reach a loss is an upper bound. With `--out`, each fit's folder and `contact.png` (one row
per target: target, then each method's fitted mask in `--methods` order) are written there.
`--merge` joins the JSON of runs split with `--only` (same settings) into one, means and speed-ups
recomputed, and with `--out` renders their contact sheet again from the recorded parameters.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import get_args

import numpy as np
import torch

from diffproxy import generators
from diffproxy.images import grid, load_image, save_png
from diffproxy.maskfit import METHODS, ExactOptions, fit_mask, load_mask, mask_target
from diffproxy.maskfit.problem import Clock
from diffproxy.search import time_to_reach
from diffproxy.perceptual import PerceptualLoss, load_backbone
from diffproxy.proxy.evaluate import HELD_OUT_SEED

PHOTO = Path(__file__).resolve().parent.parent / "diffproxy" / "assets" / "brick_photo.png"
FIGURES = ("loss", "iou", "coverage_error", "seconds", "evaluations")
PROXY_CARD_FIELDS = ("preset", "res", "steps", "samples_seen", "wall_time_s", "backbone", "fidelity")


def otsu(gray: np.ndarray) -> float:
    """Otsu's threshold of a [0, 1] image: the cut maximising the between-class variance."""
    hist, edges = np.histogram(gray, bins=256, range=(0.0, 1.0))
    p = hist / hist.sum()
    w = np.cumsum(p)
    mu = np.cumsum(p * (edges[:-1] + edges[1:]) / 2)
    between = (mu[-1] * w - mu) ** 2 / np.maximum(w * (1 - w), 1e-12)
    return float(edges[1:][int(np.argmax(between))])


def targets(args: argparse.Namespace) -> list[tuple[str, dict, object]]:
    """(name, description, MaskTarget) for every target of the run."""
    gen = generators.get("pptbf")
    out = []
    for i, params in enumerate(gen.space.sample(args.n, seed=HELD_OUT_SEED)):
        if args.only is not None and i not in args.only:
            continue
        mask = gen.render(params, args.res, seed=0)
        out.append((f"pptbf_{i:02d}", {"kind": "pptbf held-out", "params": params},
                    mask_target(mask, f"pptbf_{i:02d}", args.res)))
    if not args.no_photo:
        gray = load_image(PHOTO, "L")
        out.append(("brick_photo_otsu", {"kind": "segmented photo", "source": str(PHOTO)},
                    mask_target(gray < otsu(gray), "brick_photo_otsu", args.res)))
    for path in args.masks:
        out.append((Path(path).stem, {"kind": "file", "source": path}, load_mask(path, args.res)))
    return out


GRADIENT_METHODS = ("proxy", "exact")  # the methods whose speed-up over CMA-ES is reported


def speedup(fits: dict, method: str) -> dict:
    """CMA-ES's whole run time over the time `method` took to match CMA-ES's final loss."""
    if method not in fits or "cmaes" not in fits:
        return {}
    goal, cma_seconds = fits["cmaes"].loss, fits["cmaes"].seconds
    reach = time_to_reach(fits[method].history, goal)
    return {"cmaes_final_loss": goal, "cmaes_seconds": cma_seconds,
            "cmaes_seconds_to_its_final_loss": time_to_reach(fits["cmaes"].history, goal),
            f"{method}_seconds_to_cmaes_final_loss": reach if math.isfinite(reach) else None,
            "ratio": cma_seconds / max(reach, 1e-9) if math.isfinite(reach) else None}


def summary(rows: list[dict], method: str) -> dict:
    ratios = [r["speedup"][method]["ratio"] for r in rows if r["speedup"][method].get("ratio") is not None]
    return {"targets_reached": len(ratios), "targets": len(rows),
            "median_ratio": float(np.median(ratios)) if ratios else None,
            "geometric_mean_ratio": float(np.exp(np.mean(np.log(ratios)))) if ratios else None}


def aggregate(rows: list[dict], methods: list[str]) -> dict:
    """The run-wide figures of per-target rows: each method's means and the speed-up summaries."""
    return {"mean": {m: {k: float(np.mean([r["methods"][m][k] for r in rows])) for k in FIGURES} for m in methods},
            "speedup": {m: summary(rows, m) for m in GRADIENT_METHODS if m in methods}}


RUN_SETTINGS = ("res", "budget_seconds", "clock", "exact_batch", "methods", "seed", "target_sample_seed", "render_seed",
                "backbone")


def merge(paths: list[str], out: str | None) -> dict:
    """One result from the JSON of runs that differ only in their targets (`--only`)."""
    parts = [json.loads(Path(p).read_text()) for p in paths]
    for p, part in zip(paths[1:], parts[1:]):
        differ = [k for k in RUN_SETTINGS if part.get(k) != parts[0].get(k)]
        if differ:
            sys.exit(f"{p}: settings {differ} differ from {paths[0]}'s: only runs split by --only can be merged")
    rows = [r for part in parts for r in part["targets"]]
    result = {**{k: v for k, v in parts[0].items() if k != "targets"}, **aggregate(rows, parts[0]["methods"]),
              "merged_from": paths, "targets": rows}
    if out:
        gen, res = generators.get("pptbf"), result["res"]
        sheet = []
        for r in rows:
            if "params" not in r:
                sys.exit(f"target {r['name']} has no generator parameters: its contact sheet row cannot be rendered")
            sheet += [mask_target(gen.render(r["params"], res, seed=0), r["name"], res).mask[0, 0].numpy()]
            sheet += list(gen.render_batch([r["methods"][m]["params"] for m in result["methods"]], res,
                                           seed=result["render_seed"]))
        save_png(Path(out) / "contact.png", grid(sheet, cols=1 + len(result["methods"])))
    return result


def warm_up(proxy: torch.nn.Module | None, perceptual: PerceptualLoss, res: int) -> None:
    """First calls pay one-off costs (kernel selection, lazy imports) that no method should be timed on."""
    with torch.no_grad():
        perceptual(torch.rand(2, 1, res, res), torch.rand(1, 1, res, res))
        if proxy is not None:
            perceptual(proxy(torch.rand(2, len(proxy.space))), torch.rand(1, 1, proxy.res, proxy.res))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10, help="held-out PPTBF targets (default 10)")
    ap.add_argument("--only", type=lambda v: {int(i) for i in v.split(",")},
                    help="comma-separated indices of the held-out targets to fit (default all)")
    ap.add_argument("--res", type=int, default=128, help="target and working resolution (default 128)")
    ap.add_argument("--budget", type=float, default=120.0, help="seconds per method and target (default 120)")
    ap.add_argument("--clock", choices=get_args(Clock), default="cpu",
                    help="what budgets and times count (default cpu: this process's CPU seconds)")
    ap.add_argument("--exact-batch", type=int, default=ExactOptions.batch,
                    help=f"prior draws per screen batch of the exact method (default {ExactOptions.batch})")
    ap.add_argument("--methods", default="proxy,cmaes,powell", help="comma-separated, from " + ",".join(METHODS))
    ap.add_argument("--masks", nargs="*", default=[], help="real mask files to fit as well")
    ap.add_argument("--no-photo", action="store_true", help="skip the segmented bundled brick photo")
    ap.add_argument("--proxy", default="pptbf", help="proxy name or path for the proxy method (default pptbf)")
    ap.add_argument("--backbone", default="auto", help="perceptual backbone (default auto)")
    ap.add_argument("--seed", type=int, default=0, help="search seed of every method")
    ap.add_argument("--out", help="folder for each fit's outputs and contact.png")
    ap.add_argument("--merge", nargs="+", metavar="JSON", help="join the results of runs split with --only")
    args = ap.parse_args()
    if args.merge:
        print(json.dumps(merge(args.merge, args.out), indent=2))
        return
    methods = [m for m in args.methods.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        sys.exit(f"unknown methods {unknown}; known: {', '.join(METHODS)}")

    from diffproxy.proxy import load

    proxy = load(args.proxy) if "proxy" in methods else None
    perceptual = PerceptualLoss(load_backbone(args.backbone))
    warm_up(proxy, perceptual, args.res)
    rows, sheet = [], []
    for name, info, target in targets(args):
        fits = {m: fit_mask(target, out_dir=Path(args.out) / name / m if args.out else None, method=m,
                            time_budget=args.budget, seed=args.seed, proxy=proxy, perceptual=perceptual,
                            progress=False, max_res=args.res, force=True,
                            clock=args.clock, exact_options=ExactOptions(batch=args.exact_batch)) for m in methods}
        rows.append({"name": name, **info, "coverage": target.coverage,
                     "methods": {m: {**{k: getattr(f, k) for k in FIGURES}, "stopped": f.stopped,
                                     "params": f.params} for m, f in fits.items()},
                     "speedup": {m: speedup(fits, m) for m in GRADIENT_METHODS}})
        sheet += [target.mask[0, 0].numpy()] + [fits[m].fitted for m in methods]
        print(f"{name}: " + ", ".join(f"{m} loss {f.loss:.4f} IoU {f.iou:.3f}" for m, f in fits.items()),
              file=sys.stderr)

    result = {
        "res": args.res, "budget_seconds": args.budget, "clock": args.clock, "exact_batch": args.exact_batch,
        "methods": methods, "seed": args.seed,
        "target_sample_seed": HELD_OUT_SEED, "render_seed": 0, "backbone": perceptual.backbone_name,
        "proxy": None if proxy is None else {k: proxy.card.get(k) for k in PROXY_CARD_FIELDS},
        **aggregate(rows, methods),
        "targets": rows,
    }
    if args.out:
        save_png(Path(args.out) / "contact.png", grid(sheet, cols=1 + len(methods)))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
