"""The proxy network Ĝ(θ): mapping (θ → w) plus a synthesis network (w → image), per `NetworkConfig`."""

from __future__ import annotations

from torch import Tensor, nn

from .config import NetworkConfig
from .fourier import FourierSynthesis
from .mapping import MappingNetwork
from .stylegan import StyleGANSynthesis

_SYNTHESIS = {"stylegan2": StyleGANSynthesis, "fourier": FourierSynthesis}


class ProxyNetwork(nn.Module):
    """θ normalised to [0, 1], shape [B, P] → image [B, 1, R, R].

    `forward` returns ((img + 1)/2).clamp(0, 1), the proxy's contract; training passes
    `clamp=False` so that pixels outside [0, 1] still get gradients.
    """

    def __init__(self, c_dim: int, cfg: NetworkConfig) -> None:
        super().__init__()
        self.c_dim, self.cfg = c_dim, cfg
        self.mapping = MappingNetwork(c_dim, cfg.w_dim, cfg.mapping_layers, cfg.mapping_lr_multiplier)
        self.synthesis = _SYNTHESIS[cfg.arch](cfg)

    @property
    def res(self) -> int:
        return self.cfg.res

    def forward(self, theta: Tensor, clamp: bool = True) -> Tensor:
        img = (self.synthesis(self.mapping(theta)) + 1) * 0.5
        return img.clamp(0.0, 1.0) if clamp else img


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
