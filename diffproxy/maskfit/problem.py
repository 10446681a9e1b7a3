"""What every mask-fitting method searches: real-generator losses over normalised θ, under one clock.

The problem owns the time budget, the history (one row per real evaluation or proxy step, each with
the seconds since the start and the best real loss so far), the best real result, and the run
folder's checkpoint. `evaluate` raises `OutOfTime` once the budget is spent, so every method stops
the same way; a method keeps its own resumable state in `checkpoint(state)`. θ is normalised over
the artist range (the proxy's input); integers, bools and choices are rounded only when rendered,
and a θ whose rounded parameters were already scored in this session is answered from memory.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
import torch
from tqdm import tqdm

from ..generators.base import Generator
from ..search import RunDir
from ..search.history import HistoryRecord, RecordKind, records_from_json, records_to_json
from ..params import Params
from .loss import MaskLoss
from .target import MaskTarget

COVERAGE_PARAM = "threshold"   # the PPTBF foreground fraction: every method starts it at the target's
CHECKPOINT_SECONDS = 10.0      # the least time between two checkpoint writes
SCORE_BATCH = 8                # real masks scored together through the backbone
CONVERGED = 1e-4               # a search round improving the loss by less than this (relative) ends a fit


Clock = Literal["wall", "cpu"]   # what a budget counts: wall seconds, or this process's CPU seconds


def read_clock(clock: Clock) -> float:
    """Seconds on `clock`. CPU seconds of a one-thread fit are what it would take alone on one core,
    so comparisons at equal CPU time do not depend on what else a shared machine runs."""
    return time.process_time() if clock == "cpu" else time.perf_counter()


class OutOfTime(Exception):
    """The time budget is spent (raised by `MaskProblem.evaluate`)."""


@dataclass
class Best:
    """The best real evaluation so far: the raw parameters rendered, their scores, when it was found."""

    params: Params
    loss: float
    iou: float
    coverage_error: float
    seconds: float


class MaskProblem:
    """One fit's search state; restored from `rundir` when it holds a fit to resume."""

    def __init__(self, generator: Generator, target: MaskTarget, loss: MaskLoss, budget: float,
                 render_seed: int = 0, rundir: RunDir | None = None, progress: bool = True,
                 device: str | torch.device = "cpu", clock: Clock = "wall") -> None:
        self.generator, self.space, self.target, self.loss = generator, generator.space, target, loss
        self.clock = clock
        self.budget, self.render_seed, self.rundir, self.device = float(budget), int(render_seed), rundir, device
        self.fixed = np.array([s.is_fixed for s in self.space])
        self.discrete = [i for i, s in enumerate(self.space) if not s.is_fixed and s.kind != "float"]
        self.continuous = [i for i, s in enumerate(self.space) if not s.is_fixed and s.kind == "float"]
        self.notices: list[str] = []
        self._coverage = self._coverage_theta()
        self.start = self.with_coverage(self.space.normalize(self.space.defaults())[None])[0]
        saved = rundir.state.get("progress", {}) if rundir is not None else {}
        self.history: list[HistoryRecord] = records_from_json(saved.get("history", []))
        self.best = Best(**saved["best"]) if saved.get("best") else None
        self.state: dict[str, Any] | None = saved.get("state")
        self.stopped: str = saved.get("stopped", "")
        self.status: str = rundir.state.get("status", "running") if saved else "running"
        self.elapsed = float(saved.get("elapsed", 0.0))   # the clock when the fit was last saved
        self._t0 = read_clock(clock) - self.elapsed
        self._scored: dict[tuple, float] = {}   # loss of every parameter set rendered in this session
        self._eval_seconds, self._evaluations = 0.0, 0
        self._saved_at = time.perf_counter()
        self._bar = tqdm(total=round(self.budget), disable=not progress, leave=False, unit="s",
                         desc=f"fit {target.source}"[:40])

    # -- clock --------------------------------------------------------------------------------
    def now(self) -> float:
        """Seconds since the fit started, counting the time of the runs this one resumes."""
        return read_clock(self.clock) - self._t0

    def out_of_time(self, reserve: float = 0.0) -> bool:
        """Whether the budget is spent, or would be after `reserve` more seconds."""
        return self.now() + reserve >= self.budget

    @property
    def seconds_per_evaluation(self) -> float:
        """Mean cost of one real evaluation so far (render and score), 0 before the first."""
        return self._eval_seconds / max(self._evaluations, 1)

    # -- θ ------------------------------------------------------------------------------------
    def with_coverage(self, thetas: np.ndarray) -> np.ndarray:
        """θ rows with the coverage parameter set to the target's foreground fraction (when it has one)."""
        thetas = np.array(thetas, dtype=np.float64)
        if self._coverage is not None:
            thetas[:, self.space.index(COVERAGE_PARAM)] = self._coverage
        return thetas

    def _coverage_theta(self) -> float | None:
        """The target's foreground fraction in normalised units of the coverage parameter, clipped."""
        if COVERAGE_PARAM not in self.space or self.space[COVERAGE_PARAM].is_fixed:
            return None
        spec = self.space[COVERAGE_PARAM]
        t = (self.target.coverage - spec.artist_low) / spec.span
        if not 0.0 <= t <= 1.0:
            self.notices.append(f"the target is {100 * self.target.coverage:.1f}% foreground, outside the "
                                f"fitted range [{spec.artist_low:g}, {spec.artist_high:g}] of "
                                f"'{COVERAGE_PARAM}': the fit can only approach it")
        return min(max(t, 0.0), 1.0)

    def sample(self, n: int, seed: int) -> np.ndarray:
        """`n` normalised θ from the artist prior, coverage set to the target's."""
        return self.with_coverage(self.space.normalize(self.space.sample(n, seed=seed)))

    def params(self, theta: np.ndarray) -> Params:
        """Raw parameters of one normalised θ (discrete values rounded)."""
        return self.space.denormalize(np.clip(np.asarray(theta, dtype=np.float64), 0.0, 1.0))

    def render(self, params: list[Params], res: int | None = None) -> np.ndarray:
        """Real masks (B, R, R) at `res` (default: the target's) with the fit's generator seed."""
        return self.generator.render_batch(params, res or self.target.res, seed=self.render_seed)

    # -- evaluation and history ---------------------------------------------------------------
    def evaluate(self, thetas: np.ndarray, phase: str, force: bool = False) -> np.ndarray:
        """Real losses of normalised θ rows [N, P], each recorded; `OutOfTime` when the budget ends first.

        With `force` (a method's final evaluation) every row is scored whatever the clock says; the
        very first evaluation of a fit is always scored, so every fit has a result.
        """
        params = [self.params(theta) for theta in np.atleast_2d(thetas)]
        keys = [self._key(p) for p in params]
        first: dict[tuple, int] = {}   # the first row of each parameter set not scored yet
        for i, k in enumerate(keys):
            if k not in self._scored and k not in first:
                first[k] = i
        todo = list(first.values())
        for start in range(0, len(todo), SCORE_BATCH):
            chunk, done, images, interrupted = todo[start:start + SCORE_BATCH], [], [], False
            t0 = self.now()
            for i in chunk:
                if not force and self.best is not None and self.out_of_time():
                    break
                try:
                    images.append(self.render([params[i]])[0])
                except KeyboardInterrupt:   # keep the masks already rendered: score them, then stop
                    interrupted = True
                    break
                done.append(i)
            if images:
                scores = self.loss.score(torch.from_numpy(np.stack(images))[:, None].to(self.device))
                self._eval_seconds += self.now() - t0
                self._evaluations += len(done)
                for j, i in enumerate(done):
                    self._record_real(params[i], phase, {k: float(v[j]) for k, v in scores.items()})
            if interrupted:
                raise KeyboardInterrupt
            if len(done) < len(chunk):
                raise OutOfTime
        return np.array([self._scored[k] for k in keys])

    def _key(self, params: Params) -> tuple:
        return tuple(params[name] for name in self.space.names)

    def _record_real(self, params: Params, phase: str, score: dict[str, float]) -> None:
        seconds = self.now()
        self._scored[self._key(params)] = score["loss"]
        if self.best is None or score["loss"] < self.best.loss:
            self.best = Best(params, score["loss"], score["iou"], score["coverage_error"], seconds)
        self.history.append(HistoryRecord(len(self.history), seconds, score["loss"], self.best.loss, phase, "real",
                                          {"iou": score["iou"], "coverage_error": score["coverage_error"]}))
        self._tick()

    def log_proxy(self, phase: str, loss: float, kind: RecordKind = "proxy") -> None:
        """A step's loss row: `proxy` (proxy resolution, not comparable with real losses) or `exact` (a
        differentiable render at the working resolution); `best` stays the best real one."""
        self.history.append(HistoryRecord(len(self.history), self.now(), float(loss),
                                          self.best.loss if self.best else None, phase, kind,
                                          {"iou": None, "coverage_error": None}))
        self._tick()

    def _tick(self) -> None:
        if self.best is not None:
            self._bar.set_postfix(best=f"{self.best.loss:.4f}", iou=f"{self.best.iou:.3f}", refresh=False)
        self._bar.update(min(round(self.now()), self._bar.total) - self._bar.n)   # redraws at most every 0.1 s

    # -- persistence --------------------------------------------------------------------------
    def checkpoint_due(self) -> bool:
        """Whether `CHECKPOINT_SECONDS` have passed since the fit was last written out."""
        return time.perf_counter() - self._saved_at >= CHECKPOINT_SECONDS

    def checkpoint(self, state: dict[str, Any], force: bool = False) -> None:
        """Keep the method's resumable `state` (JSON-able); write it out every `CHECKPOINT_SECONDS`."""
        self.state = state
        if force or self.checkpoint_due():
            self.save("running")

    def save(self, status: str) -> None:
        """Write history, best result and method state to the run folder atomically (if there is one)."""
        self.status, self.elapsed = status, self.now()
        if self.rundir is None:
            return
        best = asdict(self.best) if self.best is not None else None
        self.rundir.set(status=status, progress={"elapsed": self.elapsed, "history": records_to_json(self.history),
                                                 "best": best,
                                                 "state": self.state, "stopped": self.stopped})
        self._saved_at = time.perf_counter()

    def close(self) -> None:
        self._bar.close()

