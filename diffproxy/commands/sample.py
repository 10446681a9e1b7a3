"""`diffproxy sample`: a contact sheet of random samples from a generator's artist prior."""

from __future__ import annotations

import argparse

from .. import generators
from ..images import grid, save_image
from ..errors import ParamError
from ..params import PRIORS
from ..validation import check_seed

NAME = "sample"
HELP = "write a contact sheet of random samples of a generator"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="generator name (see `diffproxy generators`)")
    p.add_argument("-n", type=int, default=64, help="number of samples (default 64)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed")
    p.add_argument("--res", type=int, default=256, help="resolution of each sample")
    p.add_argument("--prior", choices=PRIORS, default="artist",
                   help="artist: the artist prior the proxies train on; uniform: the full ranges")
    p.add_argument("-o", "--output", required=True, help="image file to write (.png, .jpg or .tif)")


def run(args: argparse.Namespace) -> int:
    gen = generators.get(args.name)
    if not 1 <= args.n <= 1024:
        raise ParamError(f"-n must be in [1, 1024], got {args.n}")
    params = gen.space.sample(args.n, seed=check_seed(args.seed), prior=args.prior)
    images = gen.render_batch(params, res=args.res, seed=args.seed)
    path = save_image(args.output, grid(list(images)))
    print(f"wrote {path} ({args.n} samples of {gen.name})")
    return 0
