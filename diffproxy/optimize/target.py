"""Optimisation targets: a photo (any size or format) or a folder of SVBRDF maps."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..checksum import sha256_file, sha256_files
from ..errors import ImageError
from ..images import centre_square, load_image

MAP_NAMES = ("basecolor", "normal", "roughness", "metallic", "height")
MIN_FRACTION = 0.5   # a target under half the optimisation resolution is refused


@dataclass
class Target:
    """The target render as Tensor[1, 3, R, R] sRGB in [0, 1], plus where it came from."""

    image: torch.Tensor
    source: str
    notices: list[str]
    maps: dict[str, torch.Tensor] | None = None
    sha256: str = ""            # of the file (or the map files) it was read from; "" for an in-memory one


def _square_resize(img: np.ndarray, res: int, name: str, notices: list[str]) -> torch.Tensor:
    h, w = img.shape[:2]
    if min(h, w) < MIN_FRACTION * res:
        raise ImageError(f"target '{name}' is {w}×{h}, much smaller than the {res}² optimisation resolution "
                         f"(at least {int(MIN_FRACTION * res)} px needed)")
    img = centre_square(img, f"target '{name}'", notices)
    t = torch.from_numpy(np.ascontiguousarray(img, dtype=np.float32))
    t = t.permute(2, 0, 1)[None] if t.ndim == 3 else t[None, None]
    if t.shape[-1] != res:
        notices.append(f"target '{name}' resized from {t.shape[-1]}² to {res}²")
        t = F.interpolate(t, size=(res, res), mode="bilinear", align_corners=False, antialias=True)
    return t.clamp(0, 1)


def load_target(path: str | Path, res: int, normal_convention: str = "directx") -> Target:
    """Read a photo or an SVBRDF map folder and bring it to `res`² (notices say what was changed)."""
    p = Path(path)
    notices: list[str] = []
    if p.is_dir():
        return _load_maps(p, res, normal_convention, notices)
    image = _square_resize(load_image(p, "RGB"), res, str(p), notices)
    for n in notices:
        print(f"notice: {n}", file=sys.stderr)
    return Target(image, str(p), notices, sha256=sha256_file(p))


def _load_maps(folder: Path, res: int, normal_convention: str, notices: list[str]) -> Target:
    from ..render import render_svbrdf

    found = {n: next(iter(sorted(folder.glob(f"{n}.*"))), None) for n in MAP_NAMES}
    if found["basecolor"] is None:
        raise ImageError(f"SVBRDF folder '{folder}' has no basecolor.* map (expected {', '.join(MAP_NAMES)})")
    maps: dict[str, torch.Tensor] = {}
    for name, f in found.items():
        if f is None:
            continue
        mode = "RGB" if name in ("basecolor", "normal") else "L"
        maps[name] = _square_resize(load_image(f, mode), res, str(f), notices)
    defaults = {"normal": torch.tensor([0.5, 0.5, 1.0]).view(1, 3, 1, 1).expand(1, 3, res, res),
                "roughness": torch.ones(1, 1, res, res), "metallic": torch.zeros(1, 1, res, res)}
    full = {k: maps.get(k, defaults.get(k)) for k in ("basecolor", "normal", "roughness", "metallic")}
    image = render_svbrdf(**full, normal_convention=normal_convention)
    for n in notices:
        print(f"notice: {n}", file=sys.stderr)
    return Target(image.detach(), str(folder), notices, maps,
                  sha256_files(f for f in found.values() if f is not None))
