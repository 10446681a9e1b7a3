"""Optimisation presets: the paper's schedule, a fast CPU one and a quick one for benchmarks."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from typing import Literal

from ..errors import DiffproxyError


@dataclass(frozen=True)
class OptimizePreset:
    """Everything that sizes a three-stage run (after the published schedule of Hu et al. 2022).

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
    lr_exact: float = 0.01          # the hybrid's Stage III: continuous θ_g through the exact generators
    halve_every: int = 200
    style_weight: float = 0.05      # Stage II: feature + α·style
    colour_weight: float = 0.0      # every stage: + γ·colour (Lab mean and std distance, losses.py)
    supersample: int = 1            # renders are made this many times finer and area-averaged to `res`
                                    # (as a photo target is; Problem.render). Off: on the photo benchmark,
                                    # 2 won on 1 of 4 targets (docs/RESULTS.md)
    hold_noise_in_proxy_stages: bool = False  # the parameters of the nodes a fixed noise source feeds
                                    # stay as they are in the stages through the proxies (Stage II;
                                    # `noise_hold.py`): a proxy that draws its pattern fainter than the
                                    # real generator leaves the noise as the only texture source there
    noise_prior_weight: float = 0.0  # every gradient stage: + this × the squared distance of those
                                    # parameters to the graph's values (`NoisePrior`; 0: off)
    checkpoint_every: int = 25
    cmaes_seconds: float = 900.0    # the gradient-free baseline's default time budget
    grid_sweeps: int = 5            # coordinate-descent grid baseline: sweeps over θ_g …
    grid_values: int = 101          # … and values tried per continuous parameter
    polish_radius: int | None = None  # the polish: count values tried on each side (None = the
    polish_sweeps: int = 3            # whole artist range, 0 = off), in at most this many sweeps,
    polish_floats: int = 11           # and values tried per continuous generator parameter (0 = none);
    polish_joint: tuple[int, ...] = (1024, 1)  # one scan per limit: a node's counts jointly up to that
                                      # many combinations (1: one count at a time);
    polish_restart: bool = True       # every scan also from Stage I's state; the lowest result is kept;
    polish_res: int | None = None     # the polish scores at this resolution (None: the preset's); a block of
    polish_coarse_res: int | None = None  # many candidates ranks them at this one first (None: off) and
    polish_confirm: int = 8           # scores this many best at `polish_res` (scan.CoarseFirst)
    placement_repeats: tuple[int, ...] = (1, 2)  # the init search tries every generator pattern turned
                                      # by 0° and 90° at each of these repeats (() = as the graph has it),
    init_search_res: int | None = None  # scores its samples at this resolution (drawn at the preset's;
                                      # None: the preset's) through the proxies, and where that is coarser
    init_confirm: int = 4             # re-scores each placement's best this-many there (0: off; also the
                                      # hybrid's), the lowest winning: no later stage changes a placement
    placement_rescan: int = 0         # then (ours_polish) the leading this-many placements (below 2: off)
                                      # each get the polish's scans from their best sample, the lowest scanned
                                      # kept: the samples rank placements before any count is searched
                                      # (off: on the brick photo 2 ended worse on every judge; docs/RESULTS.md)
    # The hybrid (`ours`, `exact`; methods.py): its init search scores with the real generators at
    # this resolution (they are exact, and cheaper than the proxies: a 32² real render and its loss
    # cost a sixth of a 64² proxy one here) …
    hybrid_search_res: int | None = 32
    hybrid_scan_res: int | None = 32  # … its polish's wide scans score at this resolution, whole-range
    hybrid_joint: tuple[int, ...] = (1024, 1)  # counts jointly up to each limit (one scan per limit),
    hybrid_floats: int = 11           # a grid on an exact node's continuous parameters,
    hybrid_scan_sweeps: int = 3       # in at most this many sweeps; then a local scan at the preset's
    hybrid_local_radius: int = 2      # resolution: counts within ± this, jointly, no grid,
    hybrid_local_sweeps: int = 2      # up to this many sweeps
    hybrid_placement_rescan: int = 4  # its init search's `placement_rescan`, with the wide scans (4: every
                                      # placement of the default repeats; 2 missed cobblestone_arcs' own)
    hybrid_carry_margin: float = 0.01  # every rescanned placement within this share of the lowest's
                                      # full-resolution loss is finished too (Stage II and the polish, from its
                                      # scanned result and its sample), the lowest polish result kept (0: off;
                                      # paving_stones' near-tied placements: `init_search.near_ties`)
    exact_loss: Literal["global", "style"] = "style"  # the hybrid's Stage III: Stage II's objective or the style loss

    def __post_init__(self) -> None:
        for what, w in (("colour weight (--colour-weight)", self.colour_weight),
                        ("noise prior weight", self.noise_prior_weight),
                        ("hybrid_carry_margin", self.hybrid_carry_margin)):
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
                raise DiffproxyError(f"preset '{self.name}': {what} must be a finite number ≥ 0, not {w!r}")
        for setting, value, none_ok in (("supersample", self.supersample, False),
                                        ("polish_confirm", self.polish_confirm, False),
                                        ("polish_coarse_res", self.polish_coarse_res, True)):
            if not (none_ok and value is None) and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise DiffproxyError(f"preset '{self.name}': {setting} must be a whole number ≥ 1"
                                     f"{' or None' if none_ok else ''}, not {value!r}")
        for setting, value in (("init_confirm", self.init_confirm), ("placement_rescan", self.placement_rescan),
                               ("hybrid_placement_rescan", self.hybrid_placement_rescan)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise DiffproxyError(f"preset '{self.name}': {setting} must be a whole number ≥ 0, not {value!r}")

    @property
    def polish_on(self) -> bool:
        """Whether the polish runs at all (`--no-polish` sets the radius to 0)."""
        return self.polish_radius != 0 and self.polish_sweeps > 0

    def to_json(self) -> dict:
        return asdict(self)

    def digest(self) -> str:
        """The first 16 hex digits of the SHA-256 of every setting: what a run folder records, so
        a run resumes only with the settings it started with (`--no-polish` changes them)."""
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:16]


PRESETS = {
    # Paper: the published schedule; the polishes score their hundreds of renders at 128².
    "paper": OptimizePreset("paper", res=256, scales=(256, 128, 64), stage1_steps=300, stage2_steps=1000,
                            stage3_steps=300, init_samples=500, init_batch=25, polish_res=128,
                            hybrid_search_res=128, hybrid_scan_res=128),
    # Fast: 128² and one fewer scale, 4–6× fewer steps and a 5× smaller init search, the polishes
    # and both init searches scored at 64² (the polish's large blocks ranked at 32² first). Trades the
    # finest detail and some robustness against local minima for minutes on 2 CPU cores.
    "fast": OptimizePreset("fast", res=128, scales=(128, 64), stage1_steps=40, stage2_steps=150,
                           stage3_steps=40, init_samples=100, init_batch=25, halve_every=50,
                           checkpoint_every=10, cmaes_seconds=60.0, grid_sweeps=2, grid_values=11, polish_res=64,
                           polish_coarse_res=32, init_search_res=64, hybrid_search_res=64, hybrid_scan_res=64),
    # Quick: the CPU proxies' own resolution (64²) at one scale, for benchmarks over many targets;
    # about 5× cheaper per step than fast, at the price of everything finer than 64² pixels. Stage III
    # runs until its style loss has levelled off (about 130 steps at lr 0.002 on the recovery targets).
    "quick": OptimizePreset("quick", res=64, scales=(64,), stage1_steps=30, stage2_steps=100,
                            stage3_steps=130, init_samples=100, init_batch=25, halve_every=40,
                            checkpoint_every=10, cmaes_seconds=30.0, grid_sweeps=2, grid_values=11),
}


def preset_changes(preset: OptimizePreset) -> dict:
    """The fields of `preset` that differ from the bundled preset of its name (all of them, as JSON,
    for a preset of another name), e.g. {"colour_weight": 0.1}, as JSON holds them (lists for tuples):
    part of a run's key, which the run folder's state file stores."""
    base = PRESETS.get(preset.name)
    mine = json.loads(json.dumps(preset.to_json()))
    if base is None:
        return mine
    theirs = json.loads(json.dumps(base.to_json()))
    return {k: v for k, v in mine.items() if v != theirs[k]}


def get_preset(name: str | OptimizePreset) -> OptimizePreset:
    """The bundled preset `name`; a preset object is returned as it is (callers take either)."""
    if isinstance(name, OptimizePreset):
        return name
    try:
        return PRESETS[name]
    except KeyError:
        raise DiffproxyError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})") from None
