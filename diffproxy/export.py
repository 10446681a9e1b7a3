"""Export a material graph at any resolution: maps (PNG, optionally EXR), the render, a tiled
preview, MaterialX and glTF.

Everything is written into a hidden staging folder beside the destination and only moved into
place once every file is complete, so an interrupted or failed export leaves nothing half-written;
a staging folder whose process was killed (SIGKILL leaves no chance to clean up) is removed by the
next export to the same destination.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import torch

from .errors import DiffproxyError, ParamError
from .generators import check_resolution
from .gltf import GLTF_NAME, GLTF_NORMAL_NAME, ORM_NAME, gltf_document, orm_image
from .graph import Evaluator, Graph, ProxyLoader, save_graph
from .images import atomic_write_bytes, ensure_writable_dir, require_openexr, save_exr, save_png, tile
from .mtlx import DEFAULT_HEIGHT_SCALE, materialx_document, xml_name
from .output_folder import Writer, folder_mode
from .render import CONVENTIONS, NormalConvention, render_maps

MAP_BITS = {"basecolor": 8, "normal": 16, "roughness": 8, "metallic": 8, "height": 16}
EXR_MAPS = ("normal", "roughness", "metallic", "height")   # the linear data maps; base colour is sRGB
DEFAULT_NORMAL_CONVENTION: NormalConvention = "opengl"     # Blender's, glTF's, MaterialX's
STAGING_OWNER = ".diffproxy-owner"                         # the `Writer` of a staging folder
EXPORT_FILES = (*(f"{name}.png" for name in MAP_BITS), *(f"{name}.exr" for name in EXR_MAPS), "render.png",
                "tiled.png", "material.mtlx", ORM_NAME, GLTF_NORMAL_NAME, GLTF_NAME, "graph.json")
"""Every file `export_material` may write into its output folder (the EXR copies and the OpenGL normal
map only with `exr` or a DirectX normal.png): what a command checks is free before it exports."""


def check_convention(convention: str) -> None:
    if convention not in CONVENTIONS:
        raise ParamError(f"normal convention '{convention}' is not one of {', '.join(CONVENTIONS)}")


def convert_normal(normal: np.ndarray, source: NormalConvention, target: NormalConvention) -> np.ndarray:
    """An (H, W, 3) normal map in [0, 1] from convention `source` to `target`: DirectX and OpenGL
    differ only in the sign of Y, i.e. green g ↔ 1 − g."""
    check_convention(source)
    check_convention(target)
    if source == target:
        return normal
    flipped = np.array(normal, dtype=np.float32, copy=True)
    flipped[..., 1] = 1.0 - flipped[..., 1]
    return flipped


def export_material(graph: Graph, output: str | os.PathLike, res: int | None = None, tile_count: int = 2,
                    mode: str | None = None, proxy_loader: ProxyLoader | None = None,
                    device: torch.device | str = "cpu", height_scale: float = DEFAULT_HEIGHT_SCALE,
                    normal_convention: NormalConvention = DEFAULT_NORMAL_CONVENTION,
                    exr: bool = False) -> dict[str, Path]:
    """Evaluate `graph` at `res`² (default: its own resolution) and write the material to `output`.

    Files: basecolor/roughness/metallic.png (8-bit), normal.png and height.png (16-bit), with
    normal.png in `normal_convention` whatever the graph's own; render.png; tiled.png (the render
    repeated `tile_count`² times); material.mtlx; material.gltf (a plane tiled `tile_count` times)
    with orm.png (and normal_opengl.png when normal.png is DirectX); graph.json (the graph as
    rendered); with `exr`, float32 EXR copies of the data maps. `mode` switches every generator
    node to "real", "proxy" or "exact" first. Returns {file name: final path}.
    """
    res = check_resolution(res if res is not None else graph.resolution)
    if isinstance(tile_count, bool) or not isinstance(tile_count, int) or not 1 <= tile_count <= 16:
        raise ParamError(f"tile count must be an integer in [1, 16], got {tile_count!r}")
    check_convention(normal_convention)
    if exr:
        require_openexr()                           # a missing package fails before the evaluation
    if mode is not None:
        graph = graph.copy()
        graph.set_all_modes(mode)
    with torch.no_grad():
        maps = Evaluator(graph, proxy_loader, device).maps(res=res)
        rendered = render_maps(maps, graph.normal_convention)
    images = {name: _to_numpy(img) for name, img in maps.items()}
    images["render"] = _to_numpy(rendered)
    images["normal"] = convert_normal(images["normal"], graph.normal_convention, normal_convention)
    return _publish(Path(output), lambda staging: _write_all(staging, graph, images, tile_count, height_scale,
                                                             normal_convention, exr))


def _to_numpy(img: torch.Tensor) -> np.ndarray:
    """First batch item as (H, W) or (H, W, 3) float32."""
    a = img[0].detach().float().cpu().numpy()
    return a[0] if a.shape[0] == 1 else np.moveaxis(a, 0, -1)


def _write_all(folder: Path, graph: Graph, images: Mapping[str, np.ndarray], tile_count: int,
               height_scale: float, normal_convention: NormalConvention, exr: bool) -> None:
    for name, bits in MAP_BITS.items():
        save_png(folder / f"{name}.png", images[name], bits=bits)
    if exr:
        for name in EXR_MAPS:
            save_exr(folder / f"{name}.exr", images[name])
    save_png(folder / "render.png", images["render"])
    save_png(folder / "tiled.png", tile(images["render"], tile_count))
    name = xml_name(graph.name)
    atomic_write_bytes(folder / "material.mtlx", materialx_document(normal_convention, height_scale, name=name))
    save_png(folder / ORM_NAME, orm_image(images["roughness"], images["metallic"]))
    gltf_normal = "normal.png"
    if normal_convention != "opengl":
        gltf_normal = GLTF_NORMAL_NAME
        save_png(folder / gltf_normal, convert_normal(images["normal"], normal_convention, "opengl"), bits=16)
    textures = {"basecolor": "basecolor.png", "orm": ORM_NAME, "normal": gltf_normal}
    atomic_write_bytes(folder / GLTF_NAME, gltf_document(name, tile_count, textures))
    save_graph(graph, folder / "graph.json")


def _publish(output: Path, write: Callable[[Path], None]) -> dict[str, Path]:
    """Run `write(staging)` in a hidden folder beside `output`, then move its files into place."""
    if output.exists() and not output.is_dir():
        raise DiffproxyError(f"output '{output}' exists and is not a folder")
    parent = ensure_writable_dir(output.absolute().parent)
    remove_stale_staging(parent, output.name)
    staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{output.name}.", suffix=".partial"))
    staging.chmod(folder_mode())   # the published folder's permissions follow the umask
    try:
        (staging / STAGING_OWNER).write_text(Writer.this_process().line())
        write(staging)
        (staging / STAGING_OWNER).unlink()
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


def remove_stale_staging(parent: Path, name: str) -> list[Path]:
    """Remove the staging folders `.{name}.*.partial` in `parent` whose writer, recorded in the
    folder's owner file, was a process on this machine that no longer runs. Folders without that
    file, or of a live or remote process, are left alone. Returns what was removed."""
    removed = []
    for folder in parent.glob(f".{name}.*.partial"):
        writer = Writer.read(folder / STAGING_OWNER)
        if writer is not None and writer.gone() and folder.is_dir() and not folder.is_symlink():
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed

