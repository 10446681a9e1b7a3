"""Named proxy configurations: the paper's network for GPUs, smaller ones for CPUs.

`paper` is the published StyleGAN2 configuration (256², cbase 16384, cmax 512, w_dim 512:
23,712,327 + 512·P parameters). `sg2-small` is the same architecture scaled down to 64² for CPU
comparison. `cpu` is the variant that learned fastest in the equal-budget comparison recorded in
docs/proxy_presets.json (benchmarks/proxy_presets.py reproduces it): a Fourier-coordinate
network whose integer parameters also feed count features (fourier.CountFeatures), alone and in
pairs (skewed layouts such as stripes; proxies shipped before the pairs existed load without them).
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import NetworkConfig, ProxyConfigError, TrainConfig


@dataclass(frozen=True)
class Preset:
    name: str
    network: NetworkConfig
    train: TrainConfig
    doc: str


PRESETS: dict[str, Preset] = {p.name: p for p in (
    Preset("paper", NetworkConfig("stylegan2", res=256, w_dim=512, cbase=16384, cmax=512),
           TrainConfig(batch=32, critic_cbase=16384, critic_cmax=512),
           "the paper's StyleGAN2 proxy (public-code channel schedule), for a GPU"),
    Preset("sg2-small", NetworkConfig("stylegan2", res=64, w_dim=128, cbase=4096, cmax=128),
           TrainConfig(batch=8),
           "the paper's architecture scaled to 64² and 128 channels, to compare on a CPU"),
    Preset("cpu", NetworkConfig("fourier", res=64, w_dim=128, frequencies=32, width=96, depth=4,
                                count_harmonics=3, count_pairs="mixed"),
           TrainConfig(batch=8, perceptual_every=4),
           "Fourier network with count features at 64²: the fastest learner on 2 CPU cores "
           "(docs/proxy_presets.md)"),
)}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ProxyConfigError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})") from None

