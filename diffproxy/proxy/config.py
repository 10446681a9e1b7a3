"""What a proxy is made of and how it is trained, as plain JSON-able records.

A `NetworkConfig` rebuilds the exact architecture of a checkpoint; a `TrainConfig` holds the
optimisation recipe. Both are stored in every run directory and model card.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping

from ..errors import DiffproxyError
from .layers import PADDING_MODES

ARCHITECTURES = ("stylegan2", "fourier")
COUNT_PAIRS = ("none", "equal", "mixed")


class ProxyConfigError(DiffproxyError, ValueError):
    """A network or training setting is invalid; the message names the field."""


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture of a proxy network.

    Shared: `res` (output size, a power of two ≥ 8), `w_dim`, the mapping MLP (`mapping_layers`,
    `mapping_lr_multiplier`) and `padding`. `stylegan2` uses `cbase`/`cmax`
    (channels at resolution r = min(cbase / r, cmax)). `fourier` uses `frequencies` (integer
    frequencies 1…K per axis), `width` and `depth` (layers at full resolution), of which the last
    `refine` are 3×3 modulated convs instead of per-pixel FiLM layers; `count_harmonics` > 0
    adds count features of the integer parameters and `count_pairs` ("none", "equal" or "mixed"
    harmonics) their pairwise skewed waves (see `fourier.CountFeatures`; configs written when it was a
    bool read true as "equal").
    """

    arch: str
    res: int
    w_dim: int
    mapping_layers: int = 4
    mapping_lr_multiplier: float = 0.01
    padding: str = "circular"
    cbase: int = 0
    cmax: int = 0
    frequencies: int = 0
    width: int = 0
    depth: int = 0
    refine: int = 0
    count_harmonics: int = 0
    count_pairs: str = "none"

    def __post_init__(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ProxyConfigError(f"network arch must be one of {ARCHITECTURES}, got '{self.arch}'")
        if self.padding not in PADDING_MODES:
            raise ProxyConfigError(f"network padding must be one of {PADDING_MODES}, got '{self.padding}'")
        if self.res < 8 or self.res & (self.res - 1):
            raise ProxyConfigError(f"network res must be a power of two ≥ 8, got {self.res}")
        needed = ("cbase", "cmax") if self.arch == "stylegan2" else ("frequencies", "width", "depth")
        for name in needed + ("w_dim", "mapping_layers"):
            if getattr(self, name) < 1:
                raise ProxyConfigError(f"network {name} must be ≥ 1 for arch '{self.arch}'")
        if isinstance(self.count_pairs, bool):
            object.__setattr__(self, "count_pairs", "equal" if self.count_pairs else "none")
        if self.count_pairs not in COUNT_PAIRS:
            raise ProxyConfigError(f"network count_pairs must be one of {COUNT_PAIRS}, got '{self.count_pairs}'")
        if self.arch == "fourier" and not 0 <= self.refine < self.depth:
            raise ProxyConfigError(f"network refine must be in [0, depth), got {self.refine}")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "NetworkConfig":
        return cls(**_known_fields(cls, d, "network"))


@dataclass(frozen=True)
class TrainConfig:
    """The optimisation recipe (defaults: the paper's no-GAN settings).

    Loss = l1_weight·L1 + feature_weight·feature + style_weight·style (+ adversarial_weight·adv).
    The perceptual terms are evaluated every `perceptual_every` steps (1 = always) on images
    resized to `perceptual_res` (0 = the proxy's own resolution): both make CPU training cheaper;
    `perceptual_every` = 0 trains on L1 alone. The critic (adversarial term) has
    min(critic_cbase / r, critic_cmax) channels at resolution r.
    """

    batch: int = 8
    lr: float = 0.0025
    beta1: float = 0.0
    beta2: float = 0.99
    l1_weight: float = 1.0
    feature_weight: float = 10.0
    style_weight: float = 1.0
    adversarial_weight: float = 0.1
    perceptual_every: int = 1
    perceptual_res: int = 0
    critic_lr: float = 0.001
    critic_cbase: int = 4096
    critic_cmax: int = 128
    r1_gamma: float = 10.0
    r1_every: int = 16
    eval_n: int = 64

    def __post_init__(self) -> None:
        for name in ("batch", "r1_every", "eval_n", "critic_cbase", "critic_cmax"):
            if getattr(self, name) < 1:
                raise ProxyConfigError(f"training {name} must be ≥ 1, got {getattr(self, name)}")
        if self.perceptual_every < 0 or self.perceptual_res < 0:
            raise ProxyConfigError("training perceptual_every and perceptual_res must be ≥ 0 (0 = off / native)")
        if not self.lr > 0:
            raise ProxyConfigError(f"training lr must be positive, got {self.lr}")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "TrainConfig":
        return cls(**_known_fields(cls, d, "training"))


def _known_fields(cls: type, d: Mapping[str, Any], what: str) -> dict[str, Any]:
    names = {f.name for f in fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise ProxyConfigError(f"unknown {what} config field(s): {', '.join(sorted(unknown))}")
    return dict(d)
