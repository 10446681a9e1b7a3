"""Stand-ins and shared checks for the graph tests: a tiny differentiable module with the proxy call
signature; batched evaluation against one parameter set at a time."""

from __future__ import annotations

import torch
from torch import nn

from diffproxy import generators


class StandInProxy(nn.Module):
    """θ normalised [B, P] → [B, 1, res, res] in [0, 1], smooth in every θ, with the proxy attributes."""

    def __init__(self, generator: str, res: int = 32, seed: int = 0):
        super().__init__()
        self.generator = generator
        self.space = generators.get(generator).space
        self.seed = seed
        self.res = res
        self.card = {"stand_in": True}
        g = torch.Generator().manual_seed(1234)
        self.register_buffer("basis", torch.rand(len(self.space), res, res, generator=g) - 0.5)

    def forward(self, theta: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(4.0 * torch.einsum("bp,pxy->bxy", theta, self.basis)).unsqueeze(1)


def standin_loader(res: int = 32, seed: int = 0):
    """A proxy loader (name → module) that builds a stand-in for any generator name."""
    return lambda name: StandInProxy(name, res=res, seed=seed)


def assert_batch_matches_singles(ev, theta, draws: torch.Tensor) -> dict[str, torch.Tensor]:
    """Evaluate θ_g = `draws` [B, P_g] as one batch and row by row; every map must agree. Returns
    the batched maps."""
    with torch.no_grad():
        batched = ev.maps(theta.replace(theta_g=draws))
        for b in range(len(draws)):
            single = ev.maps(theta.replace(theta_g=draws[b]))
            for name in batched:
                torch.testing.assert_close(batched[name][b], single[name][0], atol=1e-5, rtol=0)
    return batched
