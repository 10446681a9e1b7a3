"""`diffproxy render-generator`: render one generator image with given parameters."""

from __future__ import annotations

import argparse

from .. import generators
from ..images import save_image
from .params_arg import parse_param_options

NAME = "render-generator"
HELP = "render one image of a generator (16-bit PNG or TIFF, or 8-bit JPEG, by the file's extension)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="generator name (see `diffproxy generators`)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="set a parameter, repeatable (default: the generator's defaults)")
    p.add_argument("--res", type=int, default=256, help="image resolution")
    p.add_argument("--seed", type=int, default=0, help="generator seed (per-tile randomness)")
    p.add_argument("-o", "--output", required=True, help="image file to write: .png or .tif (16-bit), .jpg (8-bit)")


def run(args: argparse.Namespace) -> int:
    gen = generators.get(args.name)
    params = parse_param_options(gen.space, args.param)
    img = gen.render(params, res=args.res, seed=args.seed)
    path = save_image(args.output, img, bits=16)
    print(f"wrote {path}")
    return 0
