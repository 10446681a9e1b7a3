"""Proxy learning curves: held-out fidelity against images seen, and the budget projected to the target.

    python benchmarks/learning_curves.py [--runs runs] [--docs docs] [--target-l1 0.05]

For every run folder with a `log.csv`, copies the log to docs/proxy_NAME_learning_curve.csv, fits
a power law L1 ≈ a·n^(−b) to the held-out evaluations of the second half of training (the early
drop from the untrained network would flatter the slope; runs with fewer than 6 evaluations use
them all) and projects the images needed to reach
`--target-l1`; plots every curve to docs/images/proxy_learning_curves.png. Prints JSON.
The projection is an extrapolation from a short CPU run: read it as an order of magnitude.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np

from diffproxy.report import plot_curves

ROOT = Path(__file__).resolve().parent.parent


def evaluations(log: Path) -> list[tuple[int, float, float]]:
    """(images seen, held-out L1, SSIM) of every evaluation row of a training log."""
    with log.open() as f:
        return [(int(r["images_seen"]), float(r["eval_l1"]), float(r["eval_ssim"]))
                for r in csv.DictReader(f) if r.get("eval_l1")]


def projected_images(points: list[tuple[int, float, float]], target: float) -> dict:
    """Power-law fit over the later half of the evaluations; images needed for L1 = target."""
    late = points[len(points) // 2:]
    if len(late) < 3:
        late = points  # short runs: every evaluation (the early drop makes the projection optimistic)
    if len(late) < 3:
        return {"fit": None, "images_to_target": None, "note": "fewer than 3 evaluations"}
    n = np.log([p[0] for p in late])
    l1 = np.log([p[1] for p in late])
    slope, intercept = np.polyfit(n, l1, 1)
    fit = {"a": float(math.exp(intercept)), "b": float(-slope), "points": len(late)}
    if slope >= 0:
        return {"fit": fit, "images_to_target": None, "note": "L1 not falling over the later evaluations"}
    return {"fit": fit, "images_to_target": float(math.exp((math.log(target) - intercept) / slope))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=str(ROOT / "runs"))
    ap.add_argument("--docs", default=str(ROOT / "docs"))
    ap.add_argument("--target-l1", type=float, default=0.05)
    args = ap.parse_args(argv)
    docs = Path(args.docs)
    curves, report = {}, {}
    for log in sorted(Path(args.runs).glob("*/log.csv")):
        name = log.parent.name
        points = evaluations(log)
        if not points:
            continue
        shutil.copyfile(log, docs / f"proxy_{name}_learning_curve.csv")
        curves[name] = [(p[0], p[1]) for p in points]
        best = min(points, key=lambda p: p[1])
        report[name] = {"evaluations": len(points), "images_seen": points[-1][0], "last_l1": points[-1][1],
                        "last_ssim": points[-1][2], "best_l1": best[1], "best_at": best[0],
                        **projected_images(points, args.target_l1)}
    if curves:
        plot_curves(docs / "images" / "proxy_learning_curves.png", curves, xlabel="images seen",
                    ylabel="held-out L1 (cpu preset)")
    print(json.dumps({"target_l1": args.target_l1, "runs": report}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
