"""PPTBF mask quality over the artist prior: resolution independence, seams and coverage.

    .venv/bin/python benchmarks/pptbf_resolution.py [--n 40] [--seed 0]

For each sample, the 512² mask box-filtered to 128² is compared with the 128² mask (the generator
contract asks for mean |Δ| < 0.04), for the rendered anti-aliased mask and for the plain binary
mask `field > cut`. Also the contract's seam ratio, seam / (2·interior + 0.02) (≤ 1 passes; the
field itself is exactly periodic, this statistic also counts long edges that happen to lie along
the border), and the coverage error |mean(mask > ½) − threshold|. Prints JSON.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from diffproxy import generators
from diffproxy.generators.pptbf import raw_field
from diffproxy.generators.pptbf.threshold import coverage_mask, coverage_cut


def box_down(img: np.ndarray, k: int) -> np.ndarray:
    h = img.shape[0] // k
    return img.reshape(h, k, h, k).mean(axis=(1, 3))


def seam_ratio(img: np.ndarray) -> float:
    ratios = []
    for a in (img, img.T):
        ratios.append(np.abs(a[:, 0] - a[:, -1]).mean() / (2 * np.abs(np.diff(a, axis=1)).mean() + 0.02))
    return float(max(ratios))


def sample_quality(p: dict) -> dict:
    hi_field, lo_field = raw_field(p, 512), raw_field(p, 128)
    out = {}
    for name, antialias in (("antialiased", True), ("binary", False)):
        hi = coverage_mask(hi_field, coverage_cut(hi_field, p["threshold"]), antialias).numpy().astype(np.float64)
        lo = coverage_mask(lo_field, coverage_cut(lo_field, p["threshold"]), antialias).numpy().astype(np.float64)
        out[f"res_delta_{name}"] = float(np.abs(box_down(hi, 4) - lo).mean())
        if antialias:
            out["seam_ratio"] = seam_ratio(lo)
            out["coverage_error"] = float(abs((lo > 0.5).mean() - p["threshold"]))
    return out


def summary(values: list[float], limit: float) -> dict:
    v = np.array(values)
    return {"mean": round(float(v.mean()), 4), "max": round(float(v.max()), 4),
            "fraction_over_limit": round(float((v > limit).mean()), 3), "limit": limit}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="artist-prior samples (default 40)")
    ap.add_argument("--seed", type=int, default=0, help="sampling seed")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = [sample_quality(p) for p in generators.get("pptbf").space.sample(args.n, seed=args.seed)]
    report = {"n": args.n, "seed": args.seed,
              "res_delta_antialiased": summary([r["res_delta_antialiased"] for r in rows], 0.04),
              "res_delta_binary": summary([r["res_delta_binary"] for r in rows], 0.04),
              "seam_ratio": summary([r["seam_ratio"] for r in rows], 1.0),
              "coverage_error": summary([r["coverage_error"] for r in rows], 0.03)}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
