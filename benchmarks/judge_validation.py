"""Which judge orders candidates as a person does: a validation set with known answers.

    python benchmarks/judge_validation.py [--res 128] [--seed 0] [--json benchmarks/results/judge_validation.json]
                                          [--sheet docs/images/judge_validation.png]

For each target (the three CC0 photos of `benchmarks/photos.py`, each as the top-left quadrant of
the 512² photo at half size; and photo-like targets of the example graphs, as the photo benchmark
makes them), candidates whose order nobody disputes, all at the target's size, fixed seeds:

- **P**, the same pattern rendered differently: for a photo, the bottom-right quadrant (another
  crop); for a graph, the same sampled parameters with the generators' continuous ones moved by
  σ = 3 % of their range, another graph seed and another `PhotoLook` (light, tilt, noise, JPEG…);
- **P+S a**: P blended with speckle at opacity a ∈ BLENDS, once with white and once with lightly
  blurred speckle, then recoloured to the target's RGB mean and covariance as W is (a blend of
  independent fields has less contrast than either, which a spectral judge would reward for free);
- **S**: the speckle alone: Gaussian noise (white, or box-blurred by 1 px) whose RGB mean and
  covariance are the target's (so its Lab moments nearly are);
- **W**, a wrong family: other example graphs' renders and another photo, recoloured to the
  target's RGB mean and covariance;
- **D**, the right family at the wrong scale or orientation: P with the pattern at half size (a
  graph's maps tiled 2×2; the whole photo at quarter size), and for the patterns with a direction
  (bricks, planks, arcs) P turned by 90°.

Pairs a judge must order (lower = closer to the target): P < P+S(a) < P+S(a') < S for every a < a',
for both speckles (the whole chain, 10 pairs each); P < D; P < W. Judges scored: the photo
benchmark's (`diffproxy/judge.py`: colour ΔE of the Lab means and spreads, the radial log-spectrum
distance, the held-out Gram judge, and `structure`, the polar log-spectrum distance, kept because it
ordered these pairs best: chosen on them, so in-sample), for reference the optimiser's own style
term, and the candidate structure judges that were measured and not kept (defined below: the
held-out Gram on the images downsampled 2× and 4×, lightness autocorrelation maps, orientation
histograms of blurred gradients). Prints
JSON: per judge the share of pairs ordered right, overall and per kind (speckle /
scale_orientation / wrong_family), and every candidate's score.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from diffproxy.filters.blur import box_blur_px
from diffproxy.graph import graph_from_json, load_graph
from diffproxy.images import grid, load_image, save_png
from diffproxy.colour import srgb_to_lab
from diffproxy.errors import ImageError
from diffproxy.judge import (HeldOutJudge, colour_delta_e, polar_spectrum_distance, spectrum_distance,
                             windowed_lightness)
from diffproxy.photolike import PhotoLook, photolike_render, sample_prior

from photos import GRAPH_NAMES, LOOKS, PHOTO_GRAPHS, _photo, graph_path, make_target, target_names

SYNTHETIC = ("red_brick:rot90", "red_brick:plain", "wood_planks:plain", "paving_stones:plain",
             "cobblestone_arcs:plain")
DIRECTED = {"red_brick", "wood_planks", "cobblestone_arcs", "brick"}   # a 90° turn is a different pattern
WRONG = {"red_brick": ("paving_stones", "flagstones"), "wood_planks": ("cobblestone_arcs", "paving_stones"),
         "paving_stones": ("wood_planks", "red_brick"), "cobblestone_arcs": ("ceramic_tiles", "wood_planks"),
         "brick": ("paving_stones", "wood_planks"), "gravel": ("red_brick", "wood_planks"),
         "grass": ("red_brick", "ceramic_tiles")}
OTHER_PHOTO = {"red_brick": "gravel", "wood_planks": "grass", "paving_stones": "brick", "cobblestone_arcs": "grass",
               "brick": "gravel", "gravel": "brick", "grass": "brick"}
BLENDS = (0.25, 0.5, 0.75)
JITTER = 0.03


def match_colour(img: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """`img` recoloured to the target's RGB mean and covariance (whiten by its own Cholesky factor,
    colour by the target's), clamped to [0, 1]: a pattern with the target's colour but not its form."""
    def moments(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        flat = x[0].flatten(1).double()
        mean = flat.mean(1, keepdim=True)
        cov = (flat - mean) @ (flat - mean).T / flat.shape[1] + 1e-8 * torch.eye(3, dtype=flat.dtype)
        return mean, torch.linalg.cholesky(cov)

    mi, li = moments(img)
    mt, lt = moments(target)
    flat = lt @ torch.linalg.solve_triangular(li, img[0].flatten(1).double() - mi, upper=False) + mt
    return flat.view_as(img[0])[None].to(img.dtype).clamp(0, 1)


def speckle(target: torch.Tensor, seed: int, blur_px: float) -> torch.Tensor:
    """Gaussian noise with the target's RGB mean and covariance, box-blurred by `blur_px` first (0: white)."""
    noise = torch.randn(target.shape, generator=torch.Generator().manual_seed(seed), dtype=target.dtype)
    return match_colour(box_blur_px(noise, blur_px) if blur_px else noise, target)


def _quadrant(name: str, corner: str, res: int, folder: Path) -> torch.Tensor:
    """A corner quadrant (top-left `tl` or bottom-right `br`) of the photo, or `whole`, at `res`²."""
    img = torch.from_numpy(load_image(_photo(name, folder), "RGB")).permute(2, 0, 1)[None].float()
    side = min(img.shape[-2:])
    img = img[..., :side, :side]
    half = side // 2
    crop = {"tl": img[..., :half, :half], "br": img[..., half:2 * half, half:2 * half], "whole": img}[corner]
    return F.interpolate(crop, size=(res, res), mode="area").clamp(0, 1)


def _jittered_graph(graph_name: str, prior_seed: int, seed_shift: int, rng: np.random.Generator):
    """The graph with the target's sampled parameters, its seed moved by `seed_shift`, and each
    optimised continuous generator parameter moved by N(0, JITTER × its range)."""
    doc = json.loads(graph_path(graph_name).read_text())
    doc["seed"] = int(doc.get("seed", 0)) + seed_shift
    graph = graph_from_json(doc, graph_name)
    graph.set_all_modes("real")
    sample_prior(graph, prior_seed)
    for nid in graph.generator_nodes():
        space, values = graph.nodes[nid].space, dict(graph.params(nid))
        for name in graph.nodes[nid].optimize:
            spec = space[name]
            if spec.kind == "float":
                values[name] = spec.from_float(values[name] + rng.normal(0, JITTER) * (spec.high - spec.low))
        graph.set_params(nid, values)
    return graph


def _render(graph_name: str, res: int, seed: int, rot90: int = 0, scale: float = 1) -> torch.Tensor:
    """An example graph's artist-prior sample (seed) rendered photo-like."""
    graph = load_graph(graph_path(graph_name))
    graph.set_all_modes("real")
    sample_prior(graph, seed)
    return photolike_render(graph, res, PhotoLook.random(seed + 1, rot90=rot90, pattern_scale=scale), seed=seed + 2)


def candidates(name: str, res: int, folder: Path, seed: int = 0) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The target and its labelled candidates (see the module's docstring); `seed` shifts every
    candidate's seeds (the targets stay), for a second draw of the same set: the speckle, the W
    renders, and for a graph P's jitter, graph seed, look and render seed. A photo's P and D are
    fixed crops of it, the same in every draw."""
    kind, _, rest = name.partition(":")
    cands: dict[str, torch.Tensor] = {}
    if kind == "photo":
        family = rest
        target = _quadrant(rest, "tl", res, folder)
        cands["P"] = _quadrant(rest, "br", res, folder)
        cands["D half size"] = _quadrant(rest, "whole", res, folder)
    else:
        family, look_name = rest.split(":")
        k = GRAPH_NAMES.index(family)
        bench = make_target(name, res, folder)
        target = bench.image
        rot90 = 1 if look_name == "rot90" else 0
        graph = _jittered_graph(family, bench.prior_seed, 17 + 100 * seed, np.random.default_rng(5000 + k + seed))
        look = PhotoLook.random(6000 + 10 * k + LOOKS.index(look_name) + 100 * seed, rot90=rot90)
        cands["P"] = photolike_render(graph, res, look, seed=7000 + k + 100 * seed)
        cands["D half size"] = photolike_render(graph, res, PhotoLook(**{**look.to_json(), "pattern_scale": 0.5}),
                                                seed=7000 + k + 100 * seed)
        if family in DIRECTED:
            cands["D turned 90"] = photolike_render(graph, res, PhotoLook(**{**look.to_json(), "rot90": 1 - rot90}),
                                                    seed=7000 + k + 100 * seed)
    if kind == "photo" and family in DIRECTED:
        cands["D turned 90"] = torch.rot90(cands["P"], 1, dims=(-2, -1))
    for blur_px, tag in ((0.0, "white"), (1.0, "blurred")):
        s = speckle(target, 8000 + 2 * target_names().index(name) + int(blur_px) + 100 * seed, blur_px)
        for a in BLENDS:      # recoloured: a blend of independent fields has less contrast than either
            cands[f"P+S {tag} {a:g}"] = match_colour((1 - a) * cands["P"] + a * s, target)
        cands[f"S {tag}"] = s
    for i, other in enumerate(WRONG[family]):
        cands[f"W {other}"] = match_colour(_render(other, res, 9000 + 10 * i + 100 * seed), target)
    cands[f"W photo {OTHER_PHOTO[family]}"] = match_colour(_quadrant(OTHER_PHOTO[family], "tl", res, folder), target)
    return target, cands


# Candidate structure judges measured here and not kept (diffproxy/judge.py has the one that was).
def autocorrelation(img: Tensor, max_lag: int) -> Tensor:
    """Normalised autocorrelation of the lightness at lags up to ±`max_lag` pixels [B, 2m+1, 2m+1].

    The inverse FFT of the (zero-padded, so not circular) power spectrum of the windowed lightness,
    divided by the window's own autocorrelation so that a lag's value does not fall with the taper,
    then by the value at lag 0: 1 at the centre, the pattern's period, scale and orientation as
    peaks and ridges, position forgotten. Speckle of a share v of the variance scales every
    off-centre value by about 1 − v, which the radial spectrum and a Gram do not see as a loss."""
    lum = windowed_lightness(img, "the autocorrelation judge")
    h = lum.shape[-1]
    if not 1 <= max_lag < h:
        raise ImageError(f"the autocorrelation judge's max_lag must be in 1..{h - 1} for {h}² images, got {max_lag}")
    window = torch.hann_window(h, periodic=False, dtype=img.dtype, device=img.device)
    window = (window[:, None] * window[None, :])[None]

    def correlate(x: Tensor) -> Tensor:
        spec = torch.fft.rfft2(x, s=(2 * h, 2 * h))
        ac = torch.fft.irfft2(spec.abs().square(), s=(2 * h, 2 * h))
        ac = torch.fft.fftshift(ac, dim=(-2, -1))
        return ac[..., h - max_lag:h + max_lag + 1, h - max_lag:h + max_lag + 1]

    ac = correlate(lum) / correlate(window)
    return ac / ac[:, max_lag, max_lag].clamp_min(1e-12)[:, None, None]


def autocorrelation_distance(x: Tensor, target: Tensor, max_lag: int | None = None) -> Tensor:
    """Mean absolute difference of the lightness autocorrelations [B] (0 = the same, ≤ 2); lags up to
    `max_lag` (default a quarter of the side: a few periods of the pattern, where a photo's own
    estimate is still steady)."""
    lag = max_lag if max_lag is not None else x.shape[-1] // 4
    return (autocorrelation(x, lag) - autocorrelation(target, lag)).abs().mean(dim=(1, 2))


def orientation_histogram(img: Tensor, blur_px: float = 1.5, bins: int = 12) -> Tensor:
    """Share of the lightness gradients' magnitude per orientation (mod 180°) after a box blur of
    `blur_px` [B, bins]: the edges' directions, blurred first so that pixel noise adds little (the
    blur wraps around, so a border as wide as the blur is left out)."""
    lum = box_blur_px(srgb_to_lab(img)[:, :1] / 100.0, blur_px)
    edge = math.ceil(blur_px) + 1
    gx = (lum[..., 2:] - lum[..., :-2])[..., edge:-edge, edge - 1:-edge + 1]
    gy = (lum[..., 2:, :] - lum[..., :-2, :])[..., edge - 1:-edge + 1, edge:-edge]
    mag = torch.sqrt(gx**2 + gy**2).flatten(1)
    idx = torch.clamp((torch.remainder(torch.atan2(gy, gx), math.pi) / math.pi * bins).long(), max=bins - 1).flatten(1)
    hist = torch.zeros(img.shape[0], bins, dtype=img.dtype, device=img.device).scatter_add_(1, idx, mag)
    return hist / hist.sum(dim=1, keepdim=True).clamp_min(1e-12)


def orientation_distance(x: Tensor, target: Tensor) -> Tensor:
    """Total variation distance of the blurred-gradient orientation histograms [B] (0 = same, ≤ 1)."""
    return 0.5 * (orientation_histogram(x) - orientation_histogram(target)).abs().sum(dim=1)


def pairs(labels: list[str]) -> list[tuple[str, str, str]]:
    """(kind, closer, farther) for every order a person agrees on among these candidates."""
    out = []
    for tag in ("white", "blurred"):
        chain = ["P"] + [f"P+S {tag} {a:g}" for a in BLENDS] + [f"S {tag}"]
        out += [("speckle", a, b) for a, b in combinations(chain, 2)]
    out += [("scale_orientation", "P", c) for c in labels if c.startswith("D ")]
    out += [("wrong_family", "P", c) for c in labels if c.startswith("W ")]
    return out


def judges() -> dict:
    """Every judge scored: the photo benchmark's four and the candidate structure judges."""
    held_out = HeldOutJudge()
    held_out_coarse = HeldOutJudge(scales=(0.5, 0.25))
    return {
        "colour_de": lambda x, t: colour_delta_e(x, t)[0],
        "colour_std_de": lambda x, t: colour_delta_e(x, t)[1],
        "spectrum": spectrum_distance,
        "judge": held_out,
        "judge_coarse (scales 0.5, 0.25)": held_out_coarse,
        "optimiser's style term at 64² (vgg19-random-avgpool-seed0; not a judge)":
            HeldOutJudge("vgg19-random-avgpool-seed0", scales=(0.5,)),
        "autocorrelation (lags ≤ 4 px)": lambda x, t: autocorrelation_distance(x, t, 4),
        "autocorrelation (lags ≤ ¼ side)": autocorrelation_distance,
        "autocorrelation (lags ≤ ½ side)": lambda x, t: autocorrelation_distance(x, t, x.shape[-1] // 2),
        "structure (polar_spectrum)": polar_spectrum_distance,
        "orientation": orientation_distance,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--seed", type=int, default=0, help="another draw of the candidates: new speckle and W renders, and for "
                    "the graphs new P / D (jitter, graph seed, look); the targets and the photos' P / D crops stay")
    ap.add_argument("--targets", nargs="+", default=[f"photo:{p}" for p in PHOTO_GRAPHS] +
                    [f"photolike:{s}" for s in SYNTHETIC])
    ap.add_argument("--out", default="out/judge_validation", help="where the photos are cached")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--sheet", metavar="PNG", help="one row per target: target | every candidate")
    ap.add_argument("--sheet-cell", type=int, default=64)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    scorers = judges()
    scores: dict = {}
    right: dict = {j: {} for j in scorers}
    rows = []
    for name in args.targets:
        target, cands = candidates(name, args.res, folder, args.seed)
        labels = list(cands)
        batch = torch.cat([cands[c] for c in labels])
        with torch.no_grad():
            scores[name] = {j: dict(zip(labels, map(float, f(batch, target.expand_as(batch)))))
                            for j, f in scorers.items()}
        for j in scorers:
            for kind, a, b in pairs(labels):
                right[j].setdefault(kind, []).append(scores[name][j][a] < scores[name][j][b])
        rows.append([target] + [cands[c] for c in labels])
        print(f"{name}: {len(labels)} candidates", file=sys.stderr, flush=True)
    shares = {j: {"all": float(np.mean([x for v in kinds.values() for x in v])),
                  **{k: float(np.mean(v)) for k, v in kinds.items()}, "pairs": sum(len(v) for v in kinds.values())}
              for j, kinds in right.items()}
    if args.sheet:
        width = max(len(r) for r in rows)
        cells = [F.interpolate(c, size=(args.sheet_cell, args.sheet_cell), mode="area")[0].permute(1, 2, 0).numpy()
                 for r in rows for c in r + [torch.ones_like(r[0])] * (width - len(r))]
        save_png(args.sheet, grid(cells, cols=width))
    text = json.dumps({"targets": args.targets, "res": args.res, "seed": args.seed, "blends": BLENDS, "shares": shares,
                       "scores": scores}, indent=1)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
