"""CMA-ES in [0, 1]ⁿ whose whole state is a list of numbers, restored exactly on resume.

Why: `cma` keeps its mean in its own (genotype) coordinates, which leave [0, 1] near a bound, so
restarting a strategy from a saved mean fails (`cma` refuses an x0 outside the bounds) and would
lose the covariance anyway; pickling the strategy is not an option (no pickle is ever loaded). A
strategy is a pure function of its start, step size, seed and the losses it was told, so the state
saved is exactly that; `restore` replays ask/tell with the saved losses (no evaluations) and
checks that the rebuilt mean, in the optimiser's own coordinates, equals the saved one.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import cma
import numpy as np

from ..errors import CheckpointError

SIGMA0 = 0.25   # initial step size in normalised units


class ResumableCMA:
    """A silent bounded CMA-ES; `seed` must be positive (cma seeds 0 from the clock)."""

    def __init__(self, x0: Sequence[float], seed: int, sigma0: float = SIGMA0) -> None:
        self.x0, self.sigma0, self.seed = [float(v) for v in x0], float(sigma0), int(seed)
        self._rng = np.random.get_state()   # replaced by the one `cma` seeds below
        self.es = self._own_rng(lambda: cma.CMAEvolutionStrategy(
            self.x0, self.sigma0, {"bounds": [0.0, 1.0], "seed": self.seed, "verbose": -9, "verb_log": 0,
                                   "verb_disp": 0}))
        self.told: list[list[float]] = []

    def _own_rng(self, step: Callable[[], Any]) -> Any:
        """Run `step` on this strategy's random state: `cma` draws from numpy's global generator, which
        other code (or another strategy) would otherwise advance between two generations."""
        outer = np.random.get_state()
        np.random.set_state(self._rng)
        try:
            return step()
        finally:
            self._rng = np.random.get_state()
            np.random.set_state(outer)

    def ask(self) -> np.ndarray:
        """The next generation's candidates [λ, n], inside [0, 1]."""
        return np.clip(np.array(self._own_rng(self.es.ask), dtype=np.float64), 0.0, 1.0)

    def tell(self, xs: np.ndarray, losses: Sequence[float]) -> None:
        values = [float(f) for f in losses]
        self._own_rng(lambda: self.es.tell(list(np.asarray(xs)), values))
        self.told.append(values)

    def stop(self) -> bool:
        return bool(self.es.stop())

    @property
    def evaluations(self) -> int:
        return int(self.es.countevals)

    def state(self) -> dict[str, Any]:
        """Numbers only: the start, step size, seed, every generation's losses and the current mean."""
        return {"x0": self.x0, "sigma0": self.sigma0, "seed": self.seed, "told": self.told,
                "mean": np.asarray(self.es.mean, dtype=np.float64).tolist(), "sigma": float(self.es.sigma)}

    @classmethod
    def restore(cls, state: dict[str, Any]) -> "ResumableCMA":
        """The strategy `state` describes, rebuilt by replaying its generations; `CheckpointError` if it
        cannot be rebuilt exactly (a saved state of another `cma` version, or an edited one)."""
        try:
            strategy = cls(state["x0"], state["seed"], state["sigma0"])
            for losses in state["told"]:
                strategy.tell(strategy.ask(), losses)
            saved = np.asarray(state["mean"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"the saved CMA-ES state is unusable ({e}); use --force to start over") from None
        if saved.shape != strategy.es.mean.shape or not np.allclose(strategy.es.mean, saved, rtol=0, atol=1e-12):
            raise CheckpointError("the saved CMA-ES state does not replay to its saved mean (written by another "
                                  "version of cma?); use --force to start over")
        return strategy
