"""Render every example graph into docs/images/gallery/ and write docs/gallery.md.

    python benchmarks/make_gallery.py [--res 256] [--mode real|proxy]

Each graph gets one contact sheet: basecolor, normal, roughness, metallic, height and the flash-lit
render, side by side.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from diffproxy.export import export_material
from diffproxy.graph import load_graph
from diffproxy.graph.examples import EXAMPLES_DIR
from diffproxy.images import atomic_write_bytes, grid, load_image, save_png

ROOT = Path(__file__).resolve().parent.parent
SHEET = ("basecolor", "normal", "roughness", "metallic", "height", "render")


def sheet(folder: Path) -> list:
    return [load_image(folder / f"{name}.png", "RGB") for name in SHEET]


def section(stem: str, graph, mode: str, res: int) -> str:
    gens = sorted({n.type for n in graph.nodes.values() if n.kind == "generator"})
    filters = sorted({n.type for n in graph.nodes.values() if n.kind == "filter"})
    return "\n".join([
        f"## {graph.name}",
        "",
        graph.description,
        "",
        f"`{stem}` (`diffproxy/assets/graphs/{stem}.json`): generator {', '.join(f'`{g}`' for g in gens)} ({mode}); "
        f"{len(graph.nodes)} nodes; filters {', '.join(f'`{f}`' for f in filters)}.",
        "",
        f"![{graph.name}: basecolor, normal, roughness, metallic, height, render](images/gallery/{stem}.png)",
        "",
        f"Maps, render, a 2×2 tiled preview and MaterialX: "
        f"`diffproxy render {stem} --res {res} --tile 2 --mode {mode} -o out/{stem}`",
        "",
    ])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--res", type=int, default=256)
    p.add_argument("--mode", choices=("real", "proxy"), default="real")
    p.add_argument("--docs", type=Path, default=ROOT / "docs")
    args = p.parse_args(argv)
    images = args.docs / "images" / "gallery"
    parts = ["# Gallery", "",
             "The example material graphs bundled with the package (`diffproxy graphs` lists them), one per pattern generator, each evaluated at "
             f"{args.res}² with the {args.mode} generators. Left to right: basecolor, normal (DirectX), "
             "roughness, metallic, height, and the render under the flash light of `diffproxy.render`. "
             "Regenerate this page with "
             "`python benchmarks/make_gallery.py`.", ""]
    for path in sorted(EXAMPLES_DIR.glob("*.json")):
        graph = load_graph(path)
        with tempfile.TemporaryDirectory() as tmp:
            export_material(graph, Path(tmp) / "out", res=args.res, tile_count=1, mode=args.mode)
            save_png(images / f"{path.stem}.png", grid(sheet(Path(tmp) / "out"), cols=len(SHEET)))
        parts.append(section(path.stem, graph, args.mode, args.res))
        print(f"rendered {path.name}", file=sys.stderr)
    atomic_write_bytes(args.docs / "gallery.md", "\n".join(parts).encode("utf-8"))
    print(f"wrote {args.docs / 'gallery.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
