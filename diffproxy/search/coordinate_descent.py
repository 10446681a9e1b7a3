"""Coordinate descent over normalised parameters: the discrete searches that gradients cannot do.

Adam moves a relaxed count inside one integer's basin but never across to another's; the real
generator tells a few hundred count values apart at the cost of as many renders. The optimiser's
polish and `grid` baseline, the proxy inversion's polish and the mask fitter's Powell alternation
all scan values this way; only what they score differs, so the loop lives here once.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from ..params import ParamSpec

Candidates = Callable[[int, float], np.ndarray]   # (column, current value) → values to try there
Score = Callable[[np.ndarray], np.ndarray]         # candidates [C, P] → losses [C] (lower is better)


def joint_blocks(specs: Sequence[ParamSpec], groups: Sequence[object], sizes: Sequence[int],
                 joint_limit: int) -> list[list[int]]:
    """The columns searched together: per group (a generator node), its discrete columns jointly when
    their grid has at most `joint_limit` points, then every other column with candidates on its own.

    Why joint: the counts of one pattern are coupled (a plank count and its shift; 28 rows of
    alternating height against 14), and one-at-a-time moves stall where the joint scan does not.
    """
    joint = []
    for group in dict.fromkeys(groups):
        discrete = [j for j, s in enumerate(specs) if groups[j] == group and s.kind != "float" and sizes[j]]
        if len(discrete) > 1 and math.prod(sizes[j] for j in discrete) <= joint_limit:
            joint.append(discrete)
    grouped = {j for b in joint for j in b}
    return joint + [[j] for j, n in enumerate(sizes) if n and j not in grouped]


def coordinate_descent(x: np.ndarray, blocks: Sequence[Sequence[int]], candidates: Candidates, score: Score,
                       best: float, sweeps: int, after_block: Callable[[float], None] | None = None
                       ) -> tuple[np.ndarray, float, int]:
    """Minimise `score` one block of columns at a time, starting at `x` (whose loss is `best`).

    Each block tries every combination of its columns' candidates with the other columns held and
    keeps the lowest if it beats the best so far; the search stops after `sweeps` sweeps or once a
    sweep changes nothing. Returns the best x, its loss and the number of sweeps run.
    """
    x = np.array(x, dtype=np.float64)
    done = 0
    while done < sweeps:
        done, moved = done + 1, False
        for block in blocks:
            axes = [candidates(j, float(x[j])) for j in block]
            if not all(len(a) for a in axes):
                continue
            points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(block))
            trial = np.repeat(x[None], len(points), 0)
            trial[:, list(block)] = points
            losses = np.asarray(score(trial), dtype=np.float64)
            if losses.min() < best:
                best, x, moved = float(losses.min()), trial[int(losses.argmin())].copy(), True
            if after_block is not None:
                after_block(best)
        if not moved:
            break
    return x, best, done


def spec_values(spec: ParamSpec, x: float, radius: int | None = None, floats: int = 0) -> np.ndarray:
    """The usual candidates of one parameter: discrete values within `radius` of the current one
    (None: its whole artist range), `floats` values evenly over a continuous one's artist range
    (0: none), nothing for a fixed one."""
    if spec.is_fixed:
        return np.empty(0)
    if spec.kind == "float":
        return np.linspace(0.0, 1.0, floats) if floats > 1 else np.empty(0)
    if radius is None:
        return spec.integer_grid()
    now = round(spec.artist_low + x * spec.span)
    return spec.integer_grid(now - radius, now + radius)
