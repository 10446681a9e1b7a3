"""Wrap-around sampling and circular convolution: the two ways a node reads neighbouring pixels.

Everything lives on the torus, so a node's output tiles whenever its input does. Bilinear sampling
gathers the four neighbours with indices taken modulo the size (exact for any displacement, and
differentiable in both the image and the coordinates); convolutions pad circularly.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def pixel_grid(h: int, w: int, like: Tensor) -> tuple[Tensor, Tensor]:
    """Pixel coordinates (x, y) of shape [1, H, W]: pixel (row i, column j) sits at (x=j, y=i)."""
    y, x = torch.meshgrid(torch.arange(h, dtype=like.dtype, device=like.device),
                          torch.arange(w, dtype=like.dtype, device=like.device), indexing="ij")
    return x[None], y[None]


def sample_wrapped(img: Tensor, x: Tensor, y: Tensor) -> Tensor:
    """Bilinear samples of `img` [B,C,H,W] at pixel coordinates `x`, `y` ([B|1, H', W']), wrapping
    around the borders. Returns [B, C, H', W']."""
    b, c, h, w = img.shape
    bb = max(b, x.shape[0], y.shape[0])
    x, y = torch.broadcast_tensors(x, y)
    x0, y0 = torch.floor(x), torch.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    ix0, iy0 = x0.long() % w, y0.long() % h
    ix1, iy1 = (ix0 + 1) % w, (iy0 + 1) % h
    flat = img.reshape(b, c, h * w).expand(bb, c, h * w)

    def tap(iy: Tensor, ix: Tensor) -> Tensor:
        idx = (iy * w + ix).reshape(iy.shape[0], 1, -1).expand(bb, c, -1)
        return torch.gather(flat, 2, idx).reshape(bb, c, *iy.shape[1:])

    top = tap(iy0, ix0) * (1 - fx) + tap(iy0, ix1) * fx
    bottom = tap(iy1, ix0) * (1 - fx) + tap(iy1, ix1) * fx
    return top * (1 - fy) + bottom * fy


def pad_wrapped(img: Tensor, px: int, py: int) -> Tensor:
    """Circular padding by any amount (also more than the image size, unlike F.pad)."""
    h, w = img.shape[-2:]
    cols = torch.arange(-px, w + px, device=img.device) % w
    rows = torch.arange(-py, h + py, device=img.device) % h
    return img[..., rows[:, None], cols[None, :]]


def conv_wrapped(img: Tensor, kernel: Tensor) -> Tensor:
    """Depthwise circular convolution of `img` [B,C,H,W] with an odd-sized kernel, either one for
    the whole batch ([kh, kw]) or one per sample ([B, kh, kw]), applied to every channel."""
    b, c, h, w = img.shape
    k = kernel if kernel.ndim == 3 else kernel[None]
    kh, kw = k.shape[-2:]
    bb = max(b, k.shape[0])
    x = pad_wrapped(img.expand(bb, c, h, w), kw // 2, kh // 2).reshape(1, bb * c, h + kh - 1, w + kw - 1)
    weight = k.expand(bb, kh, kw).repeat_interleave(c, dim=0)[:, None]
    return F.conv2d(x, weight.to(img.dtype), groups=bb * c).reshape(bb, c, h, w)


def conv_separable_wrapped(img: Tensor, taps: Tensor) -> Tensor:
    """Circular convolution with the same 1-D kernel along rows and columns. `taps` is [K] or [B, K]."""
    t = taps if taps.ndim == 2 else taps[None]
    return conv_wrapped(conv_wrapped(img, t[:, None, :]), t[:, :, None])


def central_gradient(img: Tensor) -> tuple[Tensor, Tensor]:
    """Wrap-around central differences (d/dx along columns, d/dy along rows), per pixel."""
    dx = 0.5 * (torch.roll(img, -1, dims=-1) - torch.roll(img, 1, dims=-1))
    dy = 0.5 * (torch.roll(img, -1, dims=-2) - torch.roll(img, 1, dims=-2))
    return dx, dy
