"""CMA-ES in [0, 1]ⁿ whose whole state is a list of numbers, restored exactly on resume, and the one
loop that runs it for the optimiser and the mask fitter (`run_cmaes`).

Why: `cma` keeps its mean in its own (genotype) coordinates, which leave [0, 1] near a bound, so
restarting a strategy from a saved mean fails (`cma` refuses an x0 outside the bounds) and would
lose the covariance anyway; pickling the strategy is not an option (no pickle is ever loaded). A
strategy is a pure function of its start, step size, seed and the losses it was told, so the state
saved is exactly that; `restore` replays ask/tell with the saved losses (no evaluations) and
checks that the rebuilt mean, in the optimiser's own coordinates, equals the saved one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import cma
import numpy as np

from ..errors import CheckpointError
from .history import HistoryRecord, records_from_json, records_to_json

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
        """Numbers only: the start, step size, seed, every generation's losses, the current mean and step size."""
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
            saved, sigma = np.asarray(state["mean"], dtype=np.float64), float(state["sigma"])
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"the saved CMA-ES state is unusable ({e}); use --force to start over") from None
        if saved.shape != strategy.es.mean.shape or not np.allclose(strategy.es.mean, saved, rtol=0, atol=1e-12):
            raise CheckpointError("the saved CMA-ES state does not replay to its saved mean (written by another "
                                  "version of cma?); use --force to start over")
        if not math.isclose(float(strategy.es.sigma), sigma, rel_tol=1e-9, abs_tol=0.0):
            raise CheckpointError(f"the saved CMA-ES state does not replay to its saved step size ({sigma:g} saved, "
                                  f"{float(strategy.es.sigma):g} replayed: written by another version of cma?); "
                                  f"use --force to start over")
        return strategy


Evaluate = Callable[[np.ndarray], Sequence[float]]   # candidates [λ, n] → their losses [λ]


@dataclass
class CMAProgress:
    """Where a CMA-ES search stands: the strategy, the best point so far, the restarts made and one
    history record per generation; `to_json` is numbers only, for the caller's run folder."""

    strategy: ResumableCMA
    best_x: np.ndarray
    best_f: float = math.inf
    restarts: int = 0
    history: list[HistoryRecord] = field(default_factory=list)

    @classmethod
    def start(cls, x0: Sequence[float], seed: int) -> CMAProgress:
        """A fresh search from `x0`; its first strategy is seeded `seed + 1` (cma seeds 0 from the clock)."""
        return cls(ResumableCMA(x0, seed + 1), np.asarray(x0, dtype=np.float64))

    def to_json(self) -> dict[str, Any]:
        return {"cma": self.strategy.state(), "best_x": np.asarray(self.best_x).tolist(), "best_f": self.best_f,
                "restarts": self.restarts, "history": records_to_json(self.history)}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> CMAProgress:
        """The search `doc` describes (`CheckpointError` if its strategy cannot be rebuilt exactly); the
        mask fitter keeps only the strategy and the restarts (its problem holds the history and the best)."""
        strategy = ResumableCMA.restore(doc.get("cma", {}))
        try:
            return cls(strategy, np.asarray(doc.get("best_x", strategy.x0), dtype=np.float64),
                       float(doc.get("best_f", math.inf)), int(doc.get("restarts", 0)),
                       records_from_json(doc.get("history", [])))
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"the saved CMA-ES progress is unusable ({e}); use --force to start over") from None


def run_cmaes(evaluate: Evaluate, progress: CMAProgress, clock: Callable[[], float], budget: float,
              save: Callable[[CMAProgress, bool], None], restart: Callable[[int], np.ndarray] | None = None,
              after_generation: Callable[[CMAProgress], None] | None = None) -> CMAProgress:
    """Ask, evaluate and tell generations until `clock()` (the caller's seconds, a resumed search's
    included) reaches `budget`, or the strategy stops: then the search ends, or with `restart`
    begins a new strategy at `restart(restarts)` seeded one above the last.

    After every generation the best point and a history record (the generation's lowest loss and
    the best so far) are kept and `save(progress, False)` is called (the caller decides how often
    it writes); on Ctrl-C `save(progress, True)` before the interrupt is re-raised. An exception
    from `evaluate` (a budget the caller enforces itself) ends the search with what was saved.
    """
    try:
        while clock() < budget:
            if progress.strategy.stop():
                if restart is None:
                    break
                progress.restarts += 1
                progress.strategy = ResumableCMA(restart(progress.restarts), progress.strategy.seed + 1)
            xs = progress.strategy.ask()
            fs = np.asarray(evaluate(xs), dtype=np.float64)
            progress.strategy.tell(xs, fs.tolist())
            if fs.min() < progress.best_f:
                progress.best_f, progress.best_x = float(fs.min()), xs[int(fs.argmin())]
            progress.history.append(HistoryRecord(len(progress.history), clock(), float(fs.min()), progress.best_f,
                                                  "cmaes"))
            if after_generation is not None:
                after_generation(progress)
            save(progress, False)
    except KeyboardInterrupt:
        save(progress, True)
        raise
    return progress
