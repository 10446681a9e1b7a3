"""The `--colour-weight` option of the optimising commands (`optimize`, `demo`, `batch`)."""

from __future__ import annotations

import argparse
import dataclasses

from ..optimize.presets import OptimizePreset


def add_colour_weight_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--colour-weight", type=float, default=None, metavar="GAMMA",
                   help="weight γ of the colour term (Lab mean and spread) in every stage's loss (default: the "
                   "preset's own); 0.1 measured best in ΔE on the photo benchmark's photos "
                   "(docs/RESULTS.md)")


def with_colour_weight(preset: OptimizePreset, weight: float | None) -> OptimizePreset:
    """`preset` with `--colour-weight` in place of its own (validated by the preset: finite, ≥ 0)."""
    return preset if weight is None else dataclasses.replace(preset, colour_weight=weight)
