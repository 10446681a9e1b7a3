"""A search's history: one record per step or evaluation, each with the seconds since the search began.

Every search writes records with at least `step` and `seconds` and its loss values (the optimiser's
stages: `total` and the loss terms; the mask fitter: `loss` and the best real `best` so far), so the
time a search took to reach a loss is read the same way for all of them: the ours-vs-CMA-ES
comparisons depend on that.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping


def time_to_reach(history: Iterable[Mapping[str, Any]], goal: float, value: str = "best") -> float:
    """Seconds of the first record whose `value` is at or below `goal` (inf if none is; records
    without that value, or with None, are passed over)."""
    return next((float(r["seconds"]) for r in history if r.get(value) is not None and float(r[value]) <= goal),
                math.inf)
