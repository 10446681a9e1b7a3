"""SVBRDF renderer: Cook-Torrance GGX under a flash light, as in MATch / DiffMat.

A flat square of side `plane_size` is seen orthographically (each pixel is its own surface point),
lit by a point light at the camera, `camera_height` above the centre, with 1/d² fall-off. Light,
view and half vectors coincide, so Fresnel is f0 and the geometry term cancels the BRDF
denominator. `light_offset` moves the light sideways (the half vector then leaves the view vector;
the same approximations are kept) and `ambient` adds uniform diffuse light: both exist to render
targets *off* the optimiser's model (photolike.py), the optimiser never uses them. Everything is differentiable in every map; the clamps only zero the gradient where a
term saturates.
"""

from __future__ import annotations

import math
from typing import Literal, Mapping, get_args

import torch
from torch import Tensor

from .errors import ImageError

GAMMA = 2.2
DIELECTRIC_F0 = 0.04
MIN_ALPHA = 1e-3  # GGX with α = 0 is a delta; this keeps D and its gradient finite
OUTPUT_EPS = 1e-6
NormalConvention = Literal["directx", "opengl"]   # the sign of a normal map's green channel (Y)
CONVENTIONS: tuple[NormalConvention, ...] = get_args(NormalConvention)


def _check(name: str, img: Tensor, channels: tuple[int, ...], ref: Tensor | None) -> None:
    if not isinstance(img, Tensor) or img.ndim != 4 or img.shape[1] not in channels:
        shape = tuple(img.shape) if isinstance(img, Tensor) else type(img).__name__
        raise ImageError(f"render_svbrdf: {name} must be [B, {'|'.join(map(str, channels))}, H, W], got {shape}")
    if ref is not None and img.shape[-2:] != ref.shape[-2:]:
        raise ImageError(f"render_svbrdf: {name} is {tuple(img.shape[-2:])}, basecolor is {tuple(ref.shape[-2:])}")


def flash_geometry(h: int, w: int, plane_size: float, camera_height: float, like: Tensor,
                   offset: tuple[float, float] = (0.0, 0.0)) -> tuple[Tensor, Tensor]:
    """Unit direction to the camera (or a light at `offset` (x, y) beside it) [1, 3, H, W] and squared
    distance [1, 1, H, W] for every pixel centre of the plane (x to the right, y up: image row 0 is +y)."""
    half = 0.5 * plane_size
    xs = (torch.arange(w, dtype=like.dtype, device=like.device) + 0.5) / w * plane_size - half
    ys = half - (torch.arange(h, dtype=like.dtype, device=like.device) + 0.5) / h * plane_size
    y, x = torch.meshgrid(ys, xs, indexing="ij")
    to_cam = torch.stack([offset[0] - x, offset[1] - y, torch.full_like(x, camera_height)])[None]
    dist2 = (to_cam * to_cam).sum(dim=1, keepdim=True)
    return to_cam / dist2.sqrt(), dist2


def render_svbrdf(basecolor: Tensor, normal: Tensor, roughness: Tensor, metallic: Tensor,
                  normal_convention: str = "directx", light_intensity: float = 3300.0,
                  plane_size: float = 30.0, camera_height: float = 25.0,
                  light_offset: tuple[float, float] = (0.0, 0.0), ambient: float = 0.0) -> Tensor:
    """Render maps to an sRGB image [B, 3, H, W] in [0, 1].

    basecolor: [B, 3|1, H, W] sRGB; normal: [B, 3, H, W] in [0, 1], decoded as 2·rgb − 1 and not
    re-normalised (DirectX negates green); roughness, metallic: [B, 1, H, W]. Batches of 1 broadcast. `light_offset`: the light's (x, y)
    in plane units beside the camera; `ambient`: uniform diffuse irradiance (1 = a white diffuse
    surface at full brightness in linear terms).
    """
    if normal_convention not in CONVENTIONS:
        raise ImageError(f"render_svbrdf: normal_convention '{normal_convention}' is not one of {list(CONVENTIONS)}")
    _check("basecolor", basecolor, (1, 3), None)
    _check("normal", normal, (3,), basecolor)
    _check("roughness", roughness, (1,), basecolor)
    _check("metallic", metallic, (1,), basecolor)
    omega, dist2 = flash_geometry(*basecolor.shape[-2:], plane_size, camera_height, basecolor, light_offset)
    view = omega if tuple(light_offset) == (0.0, 0.0) else flash_geometry(
        *basecolor.shape[-2:], plane_size, camera_height, basecolor)[0]
    half = omega if view is omega else torch.nn.functional.normalize(omega + view, dim=1)

    n = 2.0 * normal - 1.0
    if normal_convention == "directx":
        n = n * torch.tensor([1.0, -1.0, 1.0], dtype=n.dtype, device=n.device).view(1, 3, 1, 1)
    n_dot = (n * omega).sum(dim=1, keepdim=True)  # n·l (= n·v = n·h under the flash)
    n_dot_h = n_dot if half is omega else (n * half).sum(dim=1, keepdim=True)
    irradiance = n_dot * light_intensity / dist2

    albedo = basecolor.clamp(0.0, 1.0).expand(-1, 3, -1, -1) ** GAMMA
    f0 = torch.lerp(torch.full_like(albedo, DIELECTRIC_F0), albedo, metallic)
    diffuse_albedo = albedo * (1.0 - metallic)

    alpha2 = (roughness * roughness).clamp_min(MIN_ALPHA) ** 2
    ggx = alpha2 / (math.pi * ((n_dot_h * n_dot_h * (alpha2 - 1.0) + 1.0) ** 2).clamp_min(1e-12))
    ggx = torch.where(n_dot > 0, ggx, torch.zeros_like(ggx))

    diffuse = ((irradiance.clamp_min(0.0) / math.pi + ambient) * diffuse_albedo).clamp(0.0, 1.0)
    specular = (irradiance * f0 * ggx / 4.0).clamp(0.0, 1.0)
    return (diffuse + specular).clamp(OUTPUT_EPS, 1.0) ** (1.0 / GAMMA)


def render_maps(maps: Mapping[str, torch.Tensor], normal_convention: str = "directx") -> torch.Tensor:
    """The flash-lit render [B, 3, H, W] (sRGB) of a graph's evaluated maps (by map name)."""
    return render_svbrdf(maps["basecolor"], maps["normal"], maps["roughness"], maps["metallic"],
                         normal_convention=normal_convention)
