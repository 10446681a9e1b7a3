"""Mask-fitting targets: any image file (or array) brought to a binary square mask, with notices.

White (1) is foreground, as in a PPTBF mask. Gray, RGB (luma), palette and 8/16-bit files are read by
`diffproxy.images.load_image`; transparency becomes the mask when the colour under it is constant
(a shape cut out of a layer), otherwise the image is composited onto black. Non-binary values are
thresholded at 0.5, a non-square image is centre-cropped, and a large one is area-averaged down to
the working resolution (`max_res`) and thresholded again. Every such change is a notice; an image
that cannot give a mask (all black, all white, too small, absurdly large) is an `ImageError`.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

from ..errors import ImageError, ParamError
from ..images import centre_square, load_image

MIN_SIDE = 32                 # the perceptual backbone's deepest layers need at least this many pixels
MAX_PIXELS = 8192 * 8192      # refuse to decode anything larger (and stay under Pillow's bomb guard)
DEFAULT_MAX_RES = 256         # working-resolution cap: the real PPTBF costs ~0.4 s per 256² mask on one core
BINARY_TOLERANCE = 1.0 / 512  # within half an 8-bit step of 0 or 1 counts as binary


@dataclass
class MaskTarget:
    """A binary mask as Tensor[1, 1, R, R] of 0/1, where it came from, and what was done to it."""

    mask: torch.Tensor
    source: str
    notices: list[str] = field(default_factory=list)

    @property
    def res(self) -> int:
        return int(self.mask.shape[-1])

    @property
    def coverage(self) -> float:
        """Foreground fraction, which the PPTBF `threshold` reproduces exactly."""
        return float(self.mask.mean())

    def at(self, res: int) -> torch.Tensor:
        """The mask at `res`² for a coarser comparison (the proxy's output): area-averaged, so soft."""
        if res == self.res:
            return self.mask
        if res < self.res:
            return F.interpolate(self.mask, size=(res, res), mode="area")
        return F.interpolate(self.mask, size=(res, res), mode="bilinear", align_corners=False)


def _alpha_and_colour(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(alpha (H, W), RGB (H, W, 3)) of an image with any transparency, else None."""
    with Image.open(path) as im:
        if not (im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info)):
            return None
        rgba = np.asarray(im.convert("RGBA"), dtype=np.float32) / 255.0
    alpha = rgba[..., 3]
    return (alpha, rgba[..., :3]) if alpha.min() < 1.0 else None


def _read(path: Path, notices: list[str]) -> np.ndarray:
    """The image as gray float (H, W), transparency resolved as the module docstring says."""
    try:
        with Image.open(path) as im:
            w, h = im.size
    except FileNotFoundError:
        raise ImageError(f"mask '{path}' does not exist") from None
    except (OSError, ValueError, Image.DecompressionBombError) as e:
        raise ImageError(f"cannot read mask '{path}': {e}") from None
    if w * h > MAX_PIXELS:
        raise ImageError(f"mask '{path}' is {w}×{h}: too large to fit (at most {MAX_PIXELS // 2 ** 20} Mpx; "
                         f"downscale it first)")
    gray = load_image(path, "L")  # readable and in range; RGBA is composited onto black here
    transparent = _alpha_and_colour(path)
    if transparent is not None:
        alpha, rgb = transparent
        seen = rgb[alpha > 0]
        if len(seen) == 0 or float(np.ptp(seen, axis=0).max()) <= BINARY_TOLERANCE * 2:
            notices.append(f"mask '{path}' is one colour with transparency: its alpha channel is the mask "
                           f"(opaque = foreground)")
            return alpha
        notices.append(f"mask '{path}' has transparency over varying colours: composited onto black "
                       f"(transparent = background)")
    return gray


def _check_two_sided(mask: np.ndarray, name: str, where: str = "") -> None:
    if mask.all() or not mask.any():
        colour, missing = ("white", "background (black)") if mask.all() else ("black", "foreground (white)")
        raise ImageError(f"mask '{name}' is all {colour}{where}: it has no {missing} pixels, so there is "
                         f"nothing to fit")


def mask_target(image: np.ndarray, name: str, max_res: int = DEFAULT_MAX_RES,
                notices: list[str] | None = None) -> MaskTarget:
    """A `MaskTarget` from a gray array (H, W) in [0, 1] (bool and uint8 accepted)."""
    if max_res < MIN_SIDE:
        raise ParamError(f"the working resolution cap must be at least {MIN_SIDE}, got {max_res}")
    notices = [] if notices is None else notices
    a = np.asarray(image)
    if a.dtype == np.uint8:
        a = a / 255.0
    a = a.astype(np.float32)
    if a.ndim != 2:
        raise ImageError(f"mask '{name}' must be a 2-D gray array, got shape {a.shape}")
    h, w = a.shape
    if min(h, w) < MIN_SIDE:
        raise ImageError(f"mask '{name}' is {w}×{h}: too small to fit (at least {MIN_SIDE}×{MIN_SIDE} px needed)")
    if not np.isfinite(a).all():
        raise ImageError(f"mask '{name}' holds NaN or infinite values")
    soft = (a > BINARY_TOLERANCE) & (a < 1.0 - BINARY_TOLERANCE)
    if soft.any():
        notices.append(f"mask '{name}' is not binary ({100 * soft.mean():.1f}% of pixels between black and "
                       f"white): thresholded at 0.5")
    binary = a > 0.5
    _check_two_sided(binary, name)
    if h != w:
        binary = centre_square(binary, f"mask '{name}'", notices)
        _check_two_sided(binary, name, " after centre-cropping")
    t = torch.from_numpy(binary.astype(np.float32))[None, None]
    side = t.shape[-1]
    if side > max_res:
        t = (F.interpolate(t, size=(max_res, max_res), mode="area") > 0.5).float()
        notices.append(f"mask '{name}' area-averaged from {side}² to the {max_res}² working resolution "
                       f"(cap) and thresholded at 0.5")
        _check_two_sided(t.numpy() > 0.5, name, f" at {max_res}²")
    return MaskTarget(t, name, notices)


def load_mask(path: str | Path, max_res: int = DEFAULT_MAX_RES) -> MaskTarget:
    """Read a mask image and bring it to a binary square of at most `max_res`² (notices on stderr)."""
    p = Path(path)
    notices: list[str] = []
    target = mask_target(_read(p, notices), str(p), max_res, notices)
    for n in target.notices:
        print(f"notice: {n}", file=sys.stderr)
    return target
