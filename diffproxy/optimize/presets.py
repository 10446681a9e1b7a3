"""Optimisation presets: the paper's schedule and a fast CPU one."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from ..errors import DiffproxyError


@dataclass(frozen=True)
class OptimizePreset:
    """Everything that sizes a three-stage run (Hu et al. 2022, §4 of the reference).

    The paper publishes Stage II's 1000 steps, its learning rates and the 500-sample init search;
    the Stage I/III lengths are ours (not published).
    """

    name: str
    res: int
    scales: tuple[int, ...]         # multi-scale loss resolutions (the paper: 256/128/64)
    stage1_steps: int
    stage2_steps: int
    stage3_steps: int
    init_samples: int               # Stage II init search (the paper: 500)
    init_batch: int
    lr_filters: float = 0.002       # Stages I and III
    lr_global: float = 0.02         # Stage II, halved every `halve_every` steps
    halve_every: int = 200
    style_weight: float = 0.05      # Stage II: feature + α·style
    checkpoint_every: int = 25

    def to_json(self) -> dict:
        return asdict(self)


PRESETS = {
    "paper": OptimizePreset("paper", res=256, scales=(256, 128, 64), stage1_steps=300, stage2_steps=1000,
                            stage3_steps=300, init_samples=500, init_batch=25),
    # Fast: 128² and one fewer scale, 4–6× fewer steps and a 5× smaller init search. Trades the
    # finest detail and some robustness against local minima for minutes on 2 CPU cores.
    "fast": OptimizePreset("fast", res=128, scales=(128, 64), stage1_steps=40, stage2_steps=150,
                           stage3_steps=40, init_samples=100, init_batch=25, halve_every=50,
                           checkpoint_every=10),
}


def get_preset(name: str) -> OptimizePreset:
    try:
        return PRESETS[name]
    except KeyError:
        raise DiffproxyError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})") from None
