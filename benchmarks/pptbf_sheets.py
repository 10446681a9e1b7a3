"""Contact sheets of the PPTBF generator, one per tiling family: 64 artist-prior samples each.

    .venv/bin/python benchmarks/pptbf_sheets.py [--res 128] [--n 64] [--out docs/images]

Every sample draws all parameters from the artist (proxy) prior, then takes its tiling from the
family's indices in turn, so a sheet shows the family across the whole proxy sub-space. Writes
`pptbf_<family>.png`, plus `pptbf_semiproctex.png` (the five structures fitted to real textures in
`SEMIPROCTEX_EXAMPLES`: masks above their display fields, at twice the resolution), and prints
JSON with the files and the mean coverage of each sheet.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from diffproxy import generators
from diffproxy.generators.pptbf import SEMIPROCTEX_EXAMPLES, from_semiproctex, pptbf_field
from diffproxy.generators.pptbf.tilings import TILINGS
from diffproxy.images import grid, save_png


def family_samples(family: str, n: int, seed: int) -> list[dict]:
    """`n` artist-prior parameter sets whose tilings cycle through the family's indices."""
    indices = [i for i, t in enumerate(TILINGS) if t.family == family]
    params = generators.get("pptbf").space.sample(n, seed=seed)
    return [{**p, "tiling": indices[k % len(indices)]} for k, p in enumerate(params)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=128, help="resolution of each sample (default 128)")
    ap.add_argument("--n", type=int, default=64, help="samples per sheet (default 64)")
    ap.add_argument("--seed", type=int, default=0, help="sampling seed")
    ap.add_argument("--out", default="docs/images", help="output folder (default docs/images)")
    args = ap.parse_args()
    gen = generators.get("pptbf")
    families = list(dict.fromkeys(t.family for t in TILINGS))
    report = {"res": args.res, "n": args.n, "seed": args.seed, "sheets": {}}
    for k, family in enumerate(families):
        params = family_samples(family, args.n, args.seed + k)
        masks = gen.render_batch(params, args.res, seed=args.seed)
        path = save_png(Path(args.out) / f"pptbf_{family}.png", grid(list(masks), cols=8))
        report["sheets"][family] = {"file": str(path), "tilings": sorted({p["tiling"] for p in params}),
                                    "mean_coverage": round(float(np.mean(masks)), 3)}
    fitted = [from_semiproctex(*SEMIPROCTEX_EXAMPLES[name]) for name in SEMIPROCTEX_EXAMPLES]
    masks = [gen.render(p, 2 * args.res, seed=args.seed) for p in fitted]
    fields = [pptbf_field(p, 2 * args.res, seed=args.seed).numpy() for p in fitted]
    path = save_png(Path(args.out) / "pptbf_semiproctex.png", grid(masks + fields, cols=len(fitted)))
    report["sheets"]["semiproctex"] = {"file": str(path), "structures": list(SEMIPROCTEX_EXAMPLES)}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
