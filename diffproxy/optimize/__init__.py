"""Graph optimisation: the paper's three stages, baselines, presets and the run API.

    from diffproxy.optimize import run
    result = run("red_brick", "photo.png", preset="fast", method="ours", out_dir="out/run")
"""

from .presets import PRESETS, OptimizePreset, get_preset
from .run import OptimizeResult, run

__all__ = ["OptimizePreset", "OptimizeResult", "PRESETS", "get_preset", "run"]
