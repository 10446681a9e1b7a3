"""Photo-like targets: a graph's maps rendered *off* the optimiser's model, then degraded like a photo.

Why: a synthetic target rendered exactly as the optimiser renders is a test the optimiser's own
model passes by construction. These targets keep a known ground truth (the sampled graph
parameters) but are lit by a light beside the camera with ambient light, seen slightly tilted and
rotated, vignetted, noisy, JPEG-compressed and gamma-shifted, and optionally show the pattern
turned by 90° or at another scale: what a photo does to a material. Each degradation is a pure
function on an sRGB batch [B, 3, H, W] in [0, 1].
"""

from __future__ import annotations

import io
import math
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from torch import Tensor

from .errors import ImageError, ParamError
from .graph import Evaluator, Graph
from .render import render_svbrdf

PatternScale = Literal[0.5, 1, 2]


def sample_prior(graph: Graph, seed: int, filter_sigma: float = 0.15) -> None:
    """Set every optimisable parameter of `graph` in place: generators from their artist prior,
    filters jittered around their values by `filter_sigma` (normalised units); fixed seeds."""
    theta = Evaluator(graph).parameters()
    rng = np.random.default_rng(seed)
    theta_f = np.clip(theta.theta_f.detach().numpy() + rng.normal(0, filter_sigma, theta.theta_f.shape), 0, 1)
    theta.replace(theta_g=theta.sample_g(1, seed=seed)[0],
                  theta_f=torch.tensor(theta_f, dtype=theta.theta_f.dtype)).write_to(graph)


def scaled_maps(graph: Graph, res: int, scale: PatternScale = 1) -> dict[str, Tensor]:
    """The graph's maps at `res`² with the pattern `scale` times as large: 2 crops a quarter of a
    (2·res)² evaluation, 0.5 tiles a (res/2)² one 2×2 (the maps are tileable, so no seam shows)."""
    if scale not in (0.5, 1, 2):
        raise ParamError(f"pattern scale must be 0.5, 1 or 2, got {scale}")
    graph = graph.copy()
    graph.set_all_modes("real")
    with torch.no_grad():
        if scale == 1:
            return Evaluator(graph).maps(res=res)
        if scale == 2:
            return {k: v[..., :res, :res] for k, v in Evaluator(graph).maps(res=2 * res).items()}
        return {k: v.repeat(1, 1, 2, 2) for k, v in Evaluator(graph).maps(res=res // 2).items()}


def relight(maps: dict[str, Tensor], normal_convention: str, light_offset: tuple[float, float],
            light_gain: float, ambient: float) -> Tensor:
    """Render under a light moved `light_offset` (plane units) off the camera, `light_gain` times as
    bright as the optimiser's flash, plus `ambient` uniform light."""
    return render_svbrdf(maps["basecolor"], maps["normal"], maps["roughness"], maps["metallic"],
                         normal_convention=normal_convention, light_intensity=3300.0 * light_gain,
                         light_offset=light_offset, ambient=ambient)


def rotate_tilt(img: Tensor, degrees: float, tilt: float) -> Tensor:
    """Rotate by `degrees` and tilt (a perspective foreshortening of strength `tilt`, 0 = none, along
    the image's vertical axis), sampling the image as a periodic texture so no border appears."""
    b, c, h, w = img.shape
    ys, xs = torch.meshgrid(torch.linspace(-1 + 1 / h, 1 - 1 / h, h, dtype=img.dtype),
                            torch.linspace(-1 + 1 / w, 1 - 1 / w, w, dtype=img.dtype), indexing="ij")
    depth = 1.0 + tilt * ys                     # farther rows (top) shrink: x, y divided by depth
    u, v = xs / depth, ys / depth
    a = math.radians(degrees)
    su = math.cos(a) * u - math.sin(a) * v
    sv = math.sin(a) * u + math.cos(a) * v
    pad = 2
    wrapped = torch.stack([torch.remainder(su + 1, 2) - 1, torch.remainder(sv + 1, 2) - 1], dim=-1)
    padded = F.pad(img, (pad, pad, pad, pad), mode="circular")
    grid = wrapped * torch.tensor([w / (w + 2 * pad), h / (h + 2 * pad)], dtype=img.dtype)
    return F.grid_sample(padded, grid[None].expand(b, -1, -1, -1).to(img.device), mode="bilinear",
                         align_corners=False)


def vignette(img: Tensor, strength: float) -> Tensor:
    """Darken towards the corners: × (1 − strength·r²), r = 1 at a corner."""
    h, w = img.shape[-2:]
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, dtype=img.dtype, device=img.device),
                            torch.linspace(-1, 1, w, dtype=img.dtype, device=img.device), indexing="ij")
    return img * (1.0 - strength * (xs**2 + ys**2) / 2.0)


def sensor_noise(img: Tensor, sigma: float, seed: int) -> Tensor:
    """Add seeded Gaussian noise of standard deviation `sigma`, clamped to [0, 1]."""
    g = torch.Generator().manual_seed(seed)
    return (img + sigma * torch.randn(img.shape, generator=g, dtype=img.dtype).to(img.device)).clamp(0, 1)


def jpeg(img: Tensor, quality: int) -> Tensor:
    """A JPEG round trip (Pillow, 4:2:0 chroma subsampling) at `quality` (1–95) of every image."""
    if not 1 <= quality <= 95:
        raise ParamError(f"JPEG quality must be in 1..95, got {quality}")
    out = []
    for one in img:
        arr = (one.clamp(0, 1).permute(1, 2, 0).cpu().numpy() * 255.0 + 0.5).astype(np.uint8)
        buf = io.BytesIO()
        Image.fromarray(arr).save(buf, format="JPEG", quality=quality)
        back = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"), dtype=np.float32) / 255.0
        out.append(torch.from_numpy(back).permute(2, 0, 1))
    return torch.stack(out).to(img)


def gamma(img: Tensor, exponent: float) -> Tensor:
    """img ** exponent: a camera's tone curve differing from sRGB's (> 1 darkens the mid-tones)."""
    if exponent <= 0:
        raise ParamError(f"gamma exponent must be positive, got {exponent}")
    return img.clamp_min(0.0) ** exponent


@dataclass(frozen=True)
class PhotoLook:
    """Every way a photo-like target departs from the optimiser's render of the same maps."""

    light_offset: tuple[float, float] = (0.0, 0.0)
    light_gain: float = 1.0
    ambient: float = 0.0
    rotation_deg: float = 0.0
    tilt: float = 0.0
    vignette: float = 0.0
    noise: float = 0.0
    jpeg_quality: int | None = None
    gamma: float = 1.0
    rot90: int = 0                     # quarter turns of the relit render (pattern and light turn)
    pattern_scale: PatternScale = 1

    @staticmethod
    def random(seed: int, rot90: int = 0, pattern_scale: PatternScale = 1) -> "PhotoLook":
        """A seeded look inside the ranges of a hand-held photo: light 3–8 units off axis (the plane is
        30 wide), 0.6–1.5× as bright, ambient 0.02–0.10, 3–15° rotation either way, tilt 0.05–0.2,
        vignetting 0.1–0.4, noise σ 0.005–0.02, JPEG quality 50–85, gamma 0.8–1.25."""
        rng = np.random.default_rng(seed)
        angle, radius = rng.uniform(0, 2 * math.pi), rng.uniform(3.0, 8.0)
        return PhotoLook(light_offset=(radius * math.cos(angle), radius * math.sin(angle)),
                         light_gain=float(rng.uniform(0.6, 1.5)), ambient=float(rng.uniform(0.02, 0.10)),
                         rotation_deg=float(rng.choice([-1, 1]) * rng.uniform(3.0, 15.0)),
                         tilt=float(rng.uniform(0.05, 0.2)), vignette=float(rng.uniform(0.1, 0.4)),
                         noise=float(rng.uniform(0.005, 0.02)), jpeg_quality=int(rng.integers(50, 86)),
                         gamma=float(np.exp(rng.uniform(np.log(0.8), np.log(1.25)))), rot90=rot90,
                         pattern_scale=pattern_scale)

    def to_json(self) -> dict:
        return asdict(self)


def photolike_render(graph: Graph, res: int, look: PhotoLook, seed: int) -> Tensor:
    """The graph's current parameters rendered as a photo would show them: [1, 3, res, res] sRGB."""
    if res < 8:
        raise ImageError(f"a photo-like target needs at least 8² pixels, got {res}²")
    maps = scaled_maps(graph, res, look.pattern_scale)
    img = relight(maps, graph.normal_convention, look.light_offset, look.light_gain, look.ambient)
    img = torch.rot90(img, look.rot90 % 4, dims=(-2, -1))
    if look.rotation_deg or look.tilt:
        img = rotate_tilt(img, look.rotation_deg, look.tilt)
    img = gamma(vignette(img, look.vignette), look.gamma)
    if look.noise:
        img = sensor_noise(img, look.noise, seed)
    if look.jpeg_quality is not None:
        img = jpeg(img, look.jpeg_quality)
    return img.clamp(0.0, 1.0)
