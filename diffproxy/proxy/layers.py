"""Building blocks of the proxy networks: equalised-lr layers, modulated convolutions, tileable resampling.

Everything is plain PyTorch (no custom ops) so one network runs on CPU and GPU alike. Padding is
selectable: `circular` keeps the network on the torus, like the generators it imitates; `zero` is
StyleGAN2's own choice and leaves border artefacts that the loss then chases.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

PADDING_MODES = ("circular", "zero")
LRELU_GAIN = math.sqrt(2.0)
ACTIVATION_CLAMP = 256.0
# [1, 3, 3, 1] binomial filter, normalised per axis; ×2 per axis when it follows a 2× zero insertion.
_BLUR_TAPS = (1.0, 3.0, 3.0, 1.0)


def lrelu(x: Tensor, clamp: float | None = None) -> Tensor:
    """Leaky ReLU (0.2) with the √2 gain that keeps activations at unit variance."""
    y = F.leaky_relu(x, 0.2) * LRELU_GAIN
    return y.clamp(-clamp, clamp) if clamp is not None else y


def pad2d(x: Tensor, pad: tuple[int, int, int, int], padding: str) -> Tensor:
    """Pad (left, right, top, bottom) by wrapping around (`circular`) or with zeros (`zero`)."""
    if padding == "circular":
        return F.pad(x, pad, mode="circular")
    return F.pad(x, pad)


def upsample_2x(x: Tensor, padding: str) -> Tensor:
    """2× up-sampling with the [1,3,3,1] filter (what bilinear interpolation computes in the interior).

    Padding by one pixel first makes the borders wrap (or see zeros) instead of being replicated.
    """
    y = F.interpolate(pad2d(x, (1, 1, 1, 1), padding), scale_factor=2, mode="bilinear", align_corners=False)
    return y[:, :, 2:-2, 2:-2]


def blur_after_transposed_conv(x: Tensor, padding: str) -> Tensor:
    """The [1,3,3,1] low-pass (gain 4) that turns a stride-2 transposed conv into a clean 2× up-sampling.

    The (1, 2) padding moves the filter's centre by half a pixel so that the feature path stays
    aligned with `upsample_2x` on the image path.
    """
    c = x.shape[1]
    taps = x.new_tensor(_BLUR_TAPS)
    taps = taps * (2.0 / taps.sum())
    x = pad2d(x, (1, 2, 1, 2), padding)
    x = F.conv2d(x, taps.view(1, 1, 1, 4).expand(c, 1, 1, 4), groups=c)
    return F.conv2d(x, taps.view(1, 1, 4, 1).expand(c, 1, 4, 1), groups=c)


def normalize_2nd_moment(x: Tensor, eps: float = 1e-8) -> Tensor:
    """x / RMS(x) over the feature axis, so the mapping's input scale does not depend on θ."""
    return x * (x.square().mean(dim=1, keepdim=True) + eps).rsqrt()


class EqualizedLinear(nn.Module):
    """A fully connected layer with equalised learning rate.

    The stored weight is N(0, 1)/lr_multiplier and is scaled by lr_multiplier/√fan_in at run time,
    so Adam's step size is the same for every layer and `lr_multiplier` slows this layer alone.
    `init_scale` shrinks the initial weights without changing that learning rate.
    """

    def __init__(self, in_features: int, out_features: int, bias_init: float = 0.0,
                 lr_multiplier: float = 1.0, activation: bool = False, init_scale: float = 1.0) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.randn(out_features, in_features) * (init_scale / lr_multiplier))
        self.bias = nn.Parameter(torch.full((out_features,), float(bias_init) / lr_multiplier))
        self.weight_gain = lr_multiplier / math.sqrt(in_features)
        self.bias_gain = lr_multiplier
        self.activation = activation

    def forward(self, x: Tensor) -> Tensor:
        y = F.linear(x, self.weight * self.weight_gain, self.bias * self.bias_gain)
        return lrelu(y) if self.activation else y


class EqualizedConv2d(nn.Module):
    """A plain convolution with equalised learning rate (weight N(0, 1) scaled by 1/√(C_in·k²))."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, padding: str = "circular") -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, kernel_size, kernel_size))
        self.bias = nn.Parameter(torch.zeros(out_channels))
        self.weight_gain = 1.0 / math.sqrt(in_channels * kernel_size ** 2)
        self.padding = padding

    def forward(self, x: Tensor) -> Tensor:
        p = self.weight.shape[-1] // 2
        return F.conv2d(pad2d(x, (p, p, p, p), self.padding), self.weight * self.weight_gain, self.bias)


class ModulatedConv2d(nn.Module):
    """StyleGAN2 weight modulation: a per-sample style s = A(w) scales the conv's input channels.

    With `demodulate`, each output channel is divided by σ_o = √(Σ (w·s)² + 1e-8), the non-fused
    equivalent of normalising the modulated weight. `up` makes it a stride-2 transposed conv
    followed by the [1,3,3,1] blur. `activation` adds the bias, lrelu·√2 and the ±256 clamp;
    without it (toRGB) the output is linear and the style is scaled by 1/√(C_in·k²) instead of
    being demodulated.
    """

    def __init__(self, in_channels: int, out_channels: int, w_dim: int, kernel_size: int = 3,
                 up: bool = False, demodulate: bool = True, activation: bool = True,
                 padding: str = "circular") -> None:
        super().__init__()
        if up and kernel_size != 3:
            raise ValueError("up-sampling modulated convs are 3×3")
        self.affine = EqualizedLinear(w_dim, in_channels, bias_init=1.0)
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, kernel_size, kernel_size))
        self.bias = nn.Parameter(torch.zeros(out_channels))
        self.style_gain = 1.0 if demodulate else 1.0 / math.sqrt(in_channels * kernel_size ** 2)
        self.up, self.demodulate, self.activation, self.padding = up, demodulate, activation, padding

    def forward(self, x: Tensor, w: Tensor) -> Tensor:
        s = self.affine(w) * self.style_gain
        y = self._convolve(x * s[:, :, None, None])
        if self.demodulate:
            d = (s.square() @ self.weight.square().sum(dim=(2, 3)).T + 1e-8).rsqrt()
            y = y * d[:, :, None, None]
        y = y + self.bias[None, :, None, None]
        return lrelu(y, ACTIVATION_CLAMP) if self.activation else y

    def _convolve(self, x: Tensor) -> Tensor:
        k = self.weight.shape[-1]
        if not self.up:
            p = k // 2
            return F.conv2d(pad2d(x, (p, p, p, p), self.padding), self.weight)
        # Transposed conv on a 1-pixel padded input, cropped back to exactly 2H × 2W: every output
        # pixel then receives all of its (wrapped) contributions.
        h, w = x.shape[-2:]
        y = F.conv_transpose2d(pad2d(x, (1, 1, 1, 1), self.padding), self.weight.transpose(0, 1), stride=2)
        y = y[:, :, 2:2 + 2 * h, 2:2 + 2 * w]
        return blur_after_transposed_conv(y, self.padding)
