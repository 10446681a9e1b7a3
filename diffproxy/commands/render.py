"""`diffproxy render`: evaluate a material graph at any resolution and export the material."""

from __future__ import annotations

import argparse

import torch

from ..errors import DiffproxyError
from ..export import DEFAULT_NORMAL_CONVENTION, export_material
from ..graph import MODES, load_graph
from ..render import CONVENTIONS

NAME = "render"
HELP = "render a material graph: PNG maps, the render, a tiled preview, MaterialX and glTF"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("graph", help="material graph JSON file (see docs/graph_format.md)")
    p.add_argument("--res", type=int, default=None, help="output resolution (default: the graph's)")
    p.add_argument("--tile", type=int, default=2, metavar="K", help="tiled preview of K×K copies (default 2)")
    p.add_argument("--mode", choices=MODES, default=None,
                   help="run every generator node as the real generator or its proxy (default: as in the graph)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    add_normal_convention(p)
    p.add_argument("--exr", action="store_true",
                   help="also write float32 EXR copies of the normal, roughness, metallic and height maps")
    p.add_argument("-o", "--output", required=True, help="output folder")


def add_normal_convention(p: argparse.ArgumentParser) -> None:
    """The option `render` and `optimize` share: which convention normal.png is written in."""
    p.add_argument("--normal-convention", choices=CONVENTIONS, default=DEFAULT_NORMAL_CONVENTION,
                   help=f"green channel of normal.png: opengl (+Y up: Blender, glTF, Unity, MaterialX) or "
                        f"directx (Unreal, Substance); default {DEFAULT_NORMAL_CONVENTION}. glTF always gets OpenGL")


def run(args: argparse.Namespace) -> int:
    try:
        torch.device(args.device)
    except RuntimeError:
        raise DiffproxyError(f"unknown device '{args.device}'") from None
    graph = load_graph(args.graph)
    files = export_material(graph, args.output, res=args.res, tile_count=args.tile, mode=args.mode,
                            device=args.device, normal_convention=args.normal_convention, exr=args.exr)
    print(f"wrote {len(files)} files to {args.output}/: {', '.join(files)}")
    return 0
