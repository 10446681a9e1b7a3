"""`diffproxy demo`: the main job on bundled defaults.

Until the optimiser ships, the demo renders a contact sheet of every generator's artist prior.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tqdm import tqdm

from .. import generators
from ..images import ensure_writable_dir, grid, save_png

NAME = "demo"
HELP = "run the main job on bundled defaults and print where the results are"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("-n", type=int, default=16, help="samples per generator")
    p.add_argument("--res", type=int, default=128)


def run(args: argparse.Namespace) -> int:
    out = ensure_writable_dir(args.output)
    for name in tqdm(generators.names(), desc="contact sheets"):
        gen = generators.get(name)
        images = gen.render_batch(gen.space.sample(args.n, seed=0), res=args.res)
        save_png(Path(out) / f"{name}.png", grid(list(images)))
    print(f"contact sheets written to {out}/")
    return 0
