"""How far the exact torch PPTBF's gradients agree with central differences, per parameter.

    .venv/bin/python benchmarks/pptbf_gradients.py [--n 4] [--res 48]

For `--n` artist-prior samples and every continuous parameter: the autograd derivative of a fixed
random weighting of the mask (weights centred on 0 and summed over rows: the mask's mean is the
threshold whatever the other parameters, so an uncentred mean would measure little else), and
central differences at steps of 1e-3 and 2.5e-4 of the range.
Where the two differences disagree the image jumps inside the step (cells switching where the
border polygon is not the true border, the lattice snapping), which no derivative can follow.
Prints JSON: per parameter, the samples whose gradient is within 5 % + 2e-3 of the 1e-3 difference
(`agree`) and of either difference (`agree_either`: a jump inside the larger step only), and the
totals over all parameters.
"""

from __future__ import annotations

import argparse
import json

import torch

from diffproxy import generators

TOLERANCE = (0.05, 2e-3)  # relative, absolute: as tests/test_generators_torch.py


def close(grad: float, fd: float) -> bool:
    return abs(grad - fd) <= TOLERANCE[0] * abs(fd) + TOLERANCE[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--res", type=int, default=48)
    args = ap.parse_args()
    torch.set_num_threads(1)
    g = generators.get("pptbf")
    weights = torch.rand(args.res, args.res, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 0.5
    rows: dict[str, dict] = {}
    for p in g.space.sample(args.n, seed=4):
        for spec in (s for s in g.space if s.kind == "float"):
            step = 1e-3 * (spec.high - spec.low)
            x = torch.tensor(min(max(float(p[spec.name]), spec.low + 2 * step), spec.high - 2 * step),
                             requires_grad=True)

            def loss(v, p=p, spec=spec):
                return (g.render_torch({**p, spec.name: v}, args.res, seed=1).double() * weights).sum() / args.res

            loss(x).backward()
            with torch.no_grad():
                fd = [float((loss(x + h) - loss(x - h)) / (2 * h)) for h in (step, step / 4)]
            grad = float(x.grad) if x.grad is not None else 0.0
            row = rows.setdefault(spec.name, {"agree": 0, "agree_either": 0, "samples": []})
            row["agree"] += close(grad, fd[0])
            row["agree_either"] += close(grad, fd[0]) or close(grad, fd[1])
            row["samples"].append({"grad": grad, "fd": fd[0], "fd_quarter_step": fd[1]})
    totals = {k: sum(r[k] for r in rows.values()) for k in ("agree", "agree_either")}
    print(json.dumps({"res": args.res, "samples": args.n, "pairs": sum(len(r["samples"]) for r in rows.values()),
                      **totals, "parameters": rows}, indent=1))


if __name__ == "__main__":
    main()
