"""The adversarial term for stochastic generators: a critic that judges (θ, image) pairs.

For highly random patterns (scratches) the L1 + perceptual loss alone averages the randomness into
blur; a conditional critic pushes the proxy towards images that look like the generator's for that
θ. Non-saturating logistic loss, R1 penalty (γ = 10) applied lazily every `r1_every` steps with
Adam's lr and betas adjusted for the lazy interval, as in StyleGAN2.
"""

from __future__ import annotations

import math
from typing import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import TrainConfig
from .layers import EqualizedConv2d, EqualizedLinear, lrelu


class ConditionalCritic(nn.Module):
    """Conv pyramid (R → 4×4) with a projection on the mapped θ: D(x, θ) = ψ(h) + ⟨φ(θ), h⟩/√D."""

    def __init__(self, c_dim: int, res: int, cbase: int, cmax: int) -> None:
        super().__init__()
        resolutions = [2 ** k for k in range(res.bit_length() - 1, 1, -1)]  # R, R/2, …, 4
        chans = [min(cbase // r, cmax) for r in resolutions]
        self.from_image = EqualizedConv2d(1, chans[0], kernel_size=1)
        self.convs = nn.ModuleList(EqualizedConv2d(c_in, c_out) for c_in, c_out in zip(chans[:-1], chans[1:]))
        self.head = EqualizedLinear(chans[-1] * 16, chans[-1], activation=True)
        self.out = EqualizedLinear(chans[-1], 1)
        self.embed = nn.Sequential(EqualizedLinear(c_dim, chans[-1], activation=True),
                                   EqualizedLinear(chans[-1], chans[-1]))

    def forward(self, image: Tensor, theta: Tensor) -> Tensor:
        x = lrelu(self.from_image(image * 2 - 1))
        for conv in self.convs:
            x = F.avg_pool2d(lrelu(conv(x)), 2)
        h = self.head(x.flatten(1))
        projection = (self.embed(theta) * h).sum(dim=1, keepdim=True) / math.sqrt(h.shape[1])
        return (self.out(h) + projection).squeeze(1)


class AdversarialTerm:
    """Owns the critic and its optimiser; gives the proxy's loss term and takes the critic's step."""

    def __init__(self, c_dim: int, res: int, cfg: TrainConfig, device: torch.device | str = "cpu") -> None:
        self.cfg = cfg
        self.critic = ConditionalCritic(c_dim, res, cfg.critic_cbase, cfg.critic_cmax).to(device)
        ratio = cfg.r1_every / (cfg.r1_every + 1)
        self.optimizer = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr * ratio,
                                          betas=(cfg.beta1 ** ratio, cfg.beta2 ** ratio))
        self.judge: nn.Module = self.critic  # replaced by a DistributedDataParallel wrapper under torchrun

    def distribute(self, wrap: Callable[[nn.Module], nn.Module]) -> None:
        """Route the critic's forward passes through `wrap(critic)` so ranks average its gradients."""
        self.judge = wrap(self.critic)

    def generator_loss(self, fake: Tensor, theta: Tensor) -> Tensor:
        """softplus(−D(fake, θ)): the non-saturating loss the proxy minimises.

        Runs the bare critic with frozen weights: only the proxy needs this gradient (and its own
        DDP wrapper averages it), so the critic's DDP wrapper stays out of it.
        """
        self.critic.requires_grad_(False)
        loss = F.softplus(-self.critic(fake, theta)).mean()
        self.critic.requires_grad_(True)
        return loss

    def critic_step(self, fake: Tensor, real: Tensor, theta: Tensor, step: int) -> dict[str, Tensor]:
        """One critic update on detached fakes; adds the lazy R1 penalty on the steps that carry it."""
        self.optimizer.zero_grad(set_to_none=True)
        logits_fake = self.judge(fake.detach(), theta)
        real = real.detach().requires_grad_(step % self.cfg.r1_every == 0)
        logits_real = self.judge(real, theta)
        loss = F.softplus(logits_fake).mean() + F.softplus(-logits_real).mean()
        terms = {"critic": loss.detach()}
        if real.requires_grad:
            (grad,) = torch.autograd.grad(logits_real.sum(), real, create_graph=True)
            r1 = grad.square().sum(dim=(1, 2, 3)).mean()
            loss = loss + r1 * (self.cfg.r1_gamma / 2) * self.cfg.r1_every
            terms["r1"] = r1.detach()
        loss.backward()
        self.optimizer.step()
        return terms
