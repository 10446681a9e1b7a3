"""Where the exact torch PPTBF differs from `render`, per sample and pixel.

    .venv/bin/python benchmarks/pptbf_equality.py [--n 100] [--res 256]

For `--n` artist-prior samples (seed = sample index, as benchmarks/torch_generators.py): the max
|render_torch − render| and the pixels over 1e-3. Where a sample has any, `render` is run again on
the float32 values that `render_torch`'s tensors hold, to tell the rounding of the parameters from
a difference in the evaluation. Prints JSON.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from diffproxy import generators

TOLERANCE = 1e-3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--res", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(1)
    g = generators.get("pptbf")
    rows = []
    for i, p in enumerate(g.space.sample(args.n, seed=0)):
        got = g.render_torch(p, args.res, seed=i).numpy()
        diff = np.abs(got - g.render(p, args.res, seed=i))
        row = {"sample": i, "max_abs_diff": float(diff.max()), "pixels_over": int((diff > TOLERANCE).sum())}
        if row["pixels_over"]:
            rounded = {k: float(np.float32(v)) if g.space[k].kind == "float" else v for k, v in p.items()}
            row["max_abs_diff_with_float32_params"] = float(np.abs(got - g.render(rounded, args.res, seed=i)).max())
        rows.append(row)
    print(json.dumps({"res": args.res, "samples": args.n, "max_abs_diff": max(r["max_abs_diff"] for r in rows),
                      "pixels_over": sum(r["pixels_over"] for r in rows), "pixels": args.n * args.res ** 2,
                      "over_tolerance": [r for r in rows if r["pixels_over"]]}, indent=1))


if __name__ == "__main__":
    main()
