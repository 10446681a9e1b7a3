"""The mapping network: normalised θ → one style vector w shared by every synthesis layer."""

from __future__ import annotations

from torch import Tensor, nn

from .layers import EqualizedLinear, normalize_2nd_moment


class MappingNetwork(nn.Module):
    """Embed θ (linear), RMS-normalise it, then an MLP of equalised-lr lrelu layers.

    θ is the only input (no latent z), so w is a deterministic function of the parameters. The
    MLP's small learning-rate multiplier (0.01 in StyleGAN2) keeps w slow-moving while the
    synthesis network adapts to it.
    """

    def __init__(self, c_dim: int, w_dim: int, num_layers: int = 4, lr_multiplier: float = 0.01) -> None:
        super().__init__()
        self.embed = EqualizedLinear(c_dim, w_dim)
        self.layers = nn.Sequential(*[EqualizedLinear(w_dim, w_dim, lr_multiplier=lr_multiplier, activation=True)
                                      for _ in range(num_layers)])

    def forward(self, theta: Tensor) -> Tensor:
        return self.layers(normalize_2nd_moment(self.embed(theta)))
