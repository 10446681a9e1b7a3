"""Export a material graph at any resolution: PNG maps, the render, a tiled preview, MaterialX.

Everything is written into a hidden staging folder beside the destination and only moved into
place once every file is complete, so an interrupted or failed export leaves nothing half-written.
The MaterialX document is plain XML (no library needed to write it): a `standard_surface` whose
inputs are `image` nodes reading the exported maps.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping

import numpy as np
import torch

from .errors import DiffproxyError, ParamError
from .generators import check_resolution
from .graph import Evaluator, Graph, ProxyLoader, save_graph
from .images import atomic_write_bytes, ensure_writable_dir, save_png, tile
from .output_folder import folder_mode
from .render import render_svbrdf

MAP_BITS = {"basecolor": 8, "normal": 8, "roughness": 8, "metallic": 8, "height": 16}
EXPORT_FILES = (*(f"{name}.png" for name in MAP_BITS), "render.png", "tiled.png", "material.mtlx", "graph.json")
"""The files `export_material` writes into its output folder."""
MATERIALX_VERSION = "1.38"
DEFAULT_HEIGHT_SCALE = 0.02


def render_maps(maps: Mapping[str, torch.Tensor], normal_convention: str = "directx") -> torch.Tensor:
    """The flash-lit render [B, 3, H, W] (sRGB) of evaluated maps."""
    return render_svbrdf(maps["basecolor"], maps["normal"], maps["roughness"], maps["metallic"],
                         normal_convention=normal_convention)


def export_material(graph: Graph, output: str | os.PathLike, res: int | None = None, tile_count: int = 2,
                    mode: str | None = None, proxy_loader: ProxyLoader | None = None,
                    device: torch.device | str = "cpu", height_scale: float = DEFAULT_HEIGHT_SCALE) -> dict[str, Path]:
    """Evaluate `graph` at `res`² (default: its own resolution) and write the material to `output`.

    Files: basecolor/normal/roughness/metallic.png (8-bit), height.png (16-bit), render.png,
    tiled.png (the render repeated `tile_count`² times), material.mtlx and graph.json (the graph
    as rendered). `mode` switches every generator node to "real" or "proxy" first. Returns
    {file name: final path}.
    """
    res = check_resolution(res if res is not None else graph.resolution)
    if isinstance(tile_count, bool) or not isinstance(tile_count, int) or not 1 <= tile_count <= 16:
        raise ParamError(f"tile count must be an integer in [1, 16], got {tile_count!r}")
    if mode is not None:
        graph = graph.copy()
        graph.set_all_modes(mode)
    with torch.no_grad():
        maps = Evaluator(graph, proxy_loader, device).maps(res=res)
        rendered = render_maps(maps, graph.normal_convention)
    images = {name: _to_numpy(img) for name, img in maps.items()}
    images["render"] = _to_numpy(rendered)
    return _publish(Path(output), lambda staging: _write_all(staging, graph, images, tile_count, height_scale))


def _to_numpy(img: torch.Tensor) -> np.ndarray:
    """First batch item as (H, W) or (H, W, 3) float32."""
    a = img[0].detach().float().cpu().numpy()
    return a[0] if a.shape[0] == 1 else np.moveaxis(a, 0, -1)


def _write_all(folder: Path, graph: Graph, images: Mapping[str, np.ndarray], tile_count: int,
               height_scale: float) -> None:
    for name, bits in MAP_BITS.items():
        save_png(folder / f"{name}.png", images[name], bits=bits)
    save_png(folder / "render.png", images["render"])
    save_png(folder / "tiled.png", tile(images["render"], tile_count))
    atomic_write_bytes(folder / "material.mtlx", materialx_document(graph.normal_convention, height_scale,
                                                                    name=_xml_name(graph.name)))
    save_graph(graph, folder / "graph.json")


def _publish(output: Path, write) -> dict[str, Path]:
    """Run `write(staging)` in a hidden folder beside `output`, then move its files into place."""
    if output.exists() and not output.is_dir():
        raise DiffproxyError(f"output '{output}' exists and is not a folder")
    parent = ensure_writable_dir(output.absolute().parent)
    staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{output.name}.", suffix=".partial"))
    staging.chmod(folder_mode())   # the published folder's permissions follow the umask
    try:
        write(staging)
        names = sorted(p.name for p in staging.iterdir())
        if output.is_dir() and not any(output.iterdir()):
            output.rmdir()
        if not output.exists():
            os.replace(staging, output)
        else:
            for name in names:
                os.replace(staging / name, output / name)
            staging.rmdir()
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return {name: output / name for name in names}


def _xml_name(text: str) -> str:
    """A valid MaterialX element name from a free-form title."""
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in Path(text).stem) or "material"
    return f"M_{name}"


def materialx_document(normal_convention: str = "directx", height_scale: float = DEFAULT_HEIGHT_SCALE,
                       name: str = "material") -> bytes:
    """A MaterialX document: standard_surface fed by image nodes reading the exported PNGs.

    MaterialX normal maps are tangent-space with +Y up (the OpenGL convention), so a DirectX map is
    read through 1 − g before the `normalmap` node. Roughness maps directly to specular_roughness:
    both square it into the GGX α. Height drives a displacement shader scaled by `height_scale`.
    """
    root = ET.Element("materialx", version=MATERIALX_VERSION)

    def node(category: str, node_name: str, out_type: str, **inputs: tuple[str, str, str]) -> None:
        el = ET.SubElement(root, category, name=node_name, type=out_type)
        for input_name, (kind, attr, value) in inputs.items():
            extra = {"colorspace": "srgb_texture"} if input_name == "file" and out_type == "color3" else {}
            ET.SubElement(el, "input", name=input_name, type=kind, **{attr: value}, **extra)

    def image(map_name: str, out_type: str) -> str:
        node("image", f"{map_name}_image", out_type, file=("filename", "value", f"{map_name}.png"),
             uaddressmode=("string", "value", "periodic"), vaddressmode=("string", "value", "periodic"))
        return f"{map_name}_image"

    image("basecolor", "color3")
    image("roughness", "float")
    image("metallic", "float")
    normal = image("normal", "vector3")
    if normal_convention == "directx":
        node("multiply", "normal_flip_y", "vector3", in1=("vector3", "nodename", normal),
             in2=("vector3", "value", "1, -1, 1"))
        node("add", "normal_opengl", "vector3", in1=("vector3", "nodename", "normal_flip_y"),
             in2=("vector3", "value", "0, 1, 0"))
        normal = "normal_opengl"
    node("normalmap", "normal_map", "vector3", **{"in": ("vector3", "nodename", normal)})
    image("height", "float")
    node("displacement", "height_displacement", "displacementshader",
         displacement=("float", "nodename", "height_image"), scale=("float", "value", f"{height_scale:g}"))
    node("standard_surface", "surface", "surfaceshader", base=("float", "value", "1"),
         base_color=("color3", "nodename", "basecolor_image"),
         specular_roughness=("float", "nodename", "roughness_image"),
         metalness=("float", "nodename", "metallic_image"), normal=("vector3", "nodename", "normal_map"))
    node("surfacematerial", name, "material", surfaceshader=("surfaceshader", "nodename", "surface"),
         displacementshader=("displacementshader", "nodename", "height_displacement"))
    ET.indent(root)
    return b'<?xml version="1.0"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
