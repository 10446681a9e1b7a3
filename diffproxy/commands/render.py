"""`diffproxy render`: evaluate a material graph at any resolution and export the material."""

from __future__ import annotations

import argparse

from ..errors import DiffproxyError
from ..export import DEFAULT_NORMAL_CONVENTION, EXPORT_FILES, export_material
from ..generators import check_resolution
from ..graph import MODES, load_graph
from ..graph.memory import check_render_fits
from ..output_folder import open_folder
from ..render import CONVENTIONS
from .device_arg import add_device_argument
from .output_options import add_output_options, emit
from .params_arg import apply_graph_param_options

NAME = "render"
HELP = "render a material graph: PNG maps, the render, a tiled preview, MaterialX and glTF"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("graph", help="material graph JSON file (see docs/graph_format.md) or a bundled example's name")
    p.add_argument("--param", action="append", metavar="NODE.PARAM=VALUE",
                   help="set a node's parameter before rendering, repeatable (default: the graph's values)")
    p.add_argument("--res", type=int, default=None, help="output resolution (default: the graph's)")
    p.add_argument("--tile", type=int, default=2, metavar="K", help="tiled preview of K×K copies (default 2)")
    p.add_argument("--mode", choices=MODES, default=None,
                   help="run every generator node as the real generator or its proxy (default: as in the graph)")
    add_device_argument(p)
    add_normal_convention(p)
    p.add_argument("--exr", action="store_true",
                   help="also write float32 EXR copies of the normal, roughness, metallic and height maps")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that holds other files (they are kept; none is overwritten)")
    add_output_options(p)


def add_normal_convention(p: argparse.ArgumentParser) -> None:
    """The option `render` and `optimize` share: which convention normal.png is written in."""
    p.add_argument("--normal-convention", choices=CONVENTIONS, default=DEFAULT_NORMAL_CONVENTION,
                   help=f"green channel of normal.png: opengl (+Y up: Blender, glTF, Unity, MaterialX) or "
                        f"directx (Unreal, Substance); default {DEFAULT_NORMAL_CONVENTION}. glTF always gets OpenGL")


def run(args: argparse.Namespace) -> int:
    graph = load_graph(args.graph)
    apply_graph_param_options(graph, args.param)
    res = check_resolution(args.res if args.res is not None else graph.resolution)
    check_render_fits(graph.name, len(graph.nodes), res, args.tile)
    with open_folder(args.output, NAME) as folder:
        theirs = folder.other_owner()
        if (theirs or folder.foreign()) and not args.force:
            what = (f"the output of `diffproxy {theirs}`" if theirs
                    else f"files diffproxy did not write ({folder.describe_foreign()})")
            raise DiffproxyError(f"output folder '{args.output}' holds {what}; choose another folder or use "
                                 f"--force")
        folder.check_free(EXPORT_FILES)
        folder.claim()
        files = export_material(graph, args.output, res=res, tile_count=args.tile, mode=args.mode,
                                device=args.device, normal_convention=args.normal_convention, exr=args.exr)
        folder.record(files.values())
    emit(args, {"graph": graph.source, "output": str(args.output), "files": {k: str(v) for k, v in files.items()}},
         [f"wrote {len(files)} files to {args.output}/: {', '.join(files)}"])
    return 0
