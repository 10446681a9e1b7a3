"""The proxy network Ĝ(θ): mapping (θ → w) plus a synthesis network (w, θ → image), per `NetworkConfig`."""

from __future__ import annotations

from typing import Sequence

from torch import Tensor, nn

from ..params import ParamSpace
from .config import NetworkConfig
from .fourier import FourierSynthesis
from .mapping import MappingNetwork
from .stylegan import StyleGANSynthesis


class ProxyNetwork(nn.Module):
    """θ normalised to [0, 1], shape [B, P] → image [B, 1, R, R].

    `forward` returns ((img + 1)/2).clamp(0, 1), the proxy's contract; training passes
    `clamp=False` so that pixels outside [0, 1] still get gradients.
    """

    def __init__(self, c_dim: int, cfg: NetworkConfig, counts: Sequence[tuple[int, float, float]] = ()) -> None:
        super().__init__()
        self.c_dim, self.cfg = c_dim, cfg
        self.mapping = MappingNetwork(c_dim, cfg.w_dim, cfg.mapping_layers, cfg.mapping_lr_multiplier)
        self.synthesis = StyleGANSynthesis(cfg) if cfg.arch == "stylegan2" else FourierSynthesis(cfg, counts)

    @classmethod
    def for_space(cls, space: ParamSpace, cfg: NetworkConfig) -> "ProxyNetwork":
        """The network for a generator's parameter space (its integer parameters feed count features)."""
        return cls(len(space), cfg, count_inputs(space))

    @property
    def res(self) -> int:
        return self.cfg.res

    def forward(self, theta: Tensor, clamp: bool = True) -> Tensor:
        img = (self.synthesis(self.mapping(theta), theta) + 1) * 0.5
        return img.clamp(0.0, 1.0) if clamp else img


def count_inputs(space: ParamSpace) -> tuple[tuple[int, float, float], ...]:
    """(index, artist low, artist span) of every integer parameter that is not fixed."""
    return tuple((i, float(s.artist_low), s.span) for i, s in enumerate(space) if s.kind == "int" and not s.is_fixed)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
