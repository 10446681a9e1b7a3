"""The best-of-K sample search: score many prior draws in batches, keep the best or the top few.

The optimiser's init search (through the proxies or the real generators), the mask fitter's screens
(through the proxy, or real renders at a low resolution) and the proxy inversion's starting points
all score draws this way, without gradients; only what they score differs, so the loop lives here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sized

import numpy as np

Score = Callable[[Any], Any]   # a batch of candidates → their losses (array or tensor, lower is better)


@dataclass(frozen=True)
class SampleScores:
    """Each candidate's loss, in the candidates' order; inf for those the search stopped before."""

    losses: np.ndarray
    scored: int

    @property
    def best(self) -> int:
        """The index of the lowest loss (the first of equals; a NaN never wins)."""
        return int(np.argmin(np.where(np.isnan(self.losses), np.inf, self.losses)))

    def top(self, k: int) -> np.ndarray:
        """The indices of the `k` lowest losses among the scored candidates, lowest first (equals in
        the candidates' order)."""
        return np.argsort(self.losses[:self.scored], kind="stable")[:k]


def score_samples(candidates: Sized, score: Score, batch: int, stop: Callable[[], bool] | None = None,
                  after_batch: Callable[[int, np.ndarray], None] | None = None) -> SampleScores:
    """Score `candidates` (an array or tensor of rows: the start, if it competes, then the prior's
    draws) `batch` rows at a time with `score`.

    `stop()` is asked before every batch but the first (so there is always a result) and ends the
    search when true; `after_batch(first_row, losses)` sees each batch's losses as they come (a
    progress bar, a real evaluation of a new leader).
    """
    losses = np.full(len(candidates), np.inf)
    scored = 0
    for i in range(0, len(candidates), batch):
        if i and stop is not None and stop():
            break
        chunk = candidates[i:i + batch]
        losses[i:i + len(chunk)] = np.asarray(score(chunk), dtype=np.float64)
        scored = i + len(chunk)
        if after_batch is not None:
            after_batch(i, losses[i:scored])
    return SampleScores(losses, scored)
