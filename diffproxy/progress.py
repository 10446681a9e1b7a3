"""One progress bar over a whole multi-stage run, with one ETA.

Each stage gets a fixed share of the bar up front (its planned units: renders scored, or seconds
of a time budget), so the bar's total and its ETA cover the whole run from the first step; a stage
that stops early (converged, out of budget) jumps to the end of its share. The ETA is tqdm's,
extrapolated from the rate so far: stages differ in cost per unit (a gradient step, a render at the
polish's lower resolution), so it firms up as the run goes.
"""

from __future__ import annotations

from typing import Sequence

from tqdm import tqdm

BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}{postfix}"


class RunProgress:
    """Made before the stages (which hold it) and shown once `plan` has sized them. Disabled, or
    before `plan`, every method does nothing."""

    def __init__(self, enabled: bool = True, desc: str = "run"):
        self.enabled = False
        self._wanted, self._desc = enabled, desc
        self._shares: dict[str, float] = {}
        self._start: dict[str, float] = {}
        self._stage: str | None = None
        self._bar: tqdm | None = None

    def plan(self, stages: Sequence[tuple[str, float]], done: Sequence[str] = ()) -> None:
        """`stages`: (name, share) in run order; `done`: those a resumed run has finished (the bar
        starts after them, and they do not count towards the rate)."""
        if not self._wanted:
            return
        self._shares = {name: max(float(share), 0.0) for name, share in stages}
        offset = 0.0
        for name, _ in stages:
            self._start[name] = offset
            offset += self._shares[name]
        self.enabled = self._wanted and offset > 0
        if self.enabled:
            initial = sum(self._shares[name] for name in done if name in self._shares)
            self._bar = tqdm(total=offset, initial=initial, bar_format=BAR_FORMAT, desc=self._desc,
                             dynamic_ncols=True)

    def begin(self, stage: str) -> None:
        """Start `stage`; its updates fill its planned share."""
        if not self.enabled:
            return
        self._stage = stage
        self._move_to(self._start.get(stage, 0.0))
        self._bar.set_description_str(f"{self._desc} {stage}", refresh=False)

    def update(self, units: float = 1, **postfix: float) -> None:
        """The current stage did `units` more of its planned units; `postfix` shows its losses."""
        if not self.enabled or self._stage is None:
            return
        end = self._start.get(self._stage, 0.0) + self._shares.get(self._stage, 0.0)
        if postfix:
            self._bar.set_postfix({k: f"{v:.4f}" for k, v in postfix.items()}, refresh=False)
        self._move_to(min(self._bar.n + units, end))

    def end(self, stage: str) -> None:
        """`stage` is done: the bar stands at the end of its share, however early it stopped."""
        if not self.enabled:
            return
        self._move_to(self._start.get(stage, 0.0) + self._shares.get(stage, 0.0))
        self._stage = None

    @property
    def position(self) -> tuple[float, float]:
        """(units done, units planned) on the bar: (0, 0) while disabled or before `plan`."""
        return (self._bar.n, self._bar.total) if self._bar is not None else (0.0, 0.0)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()

    def _move_to(self, position: float) -> None:
        if position > self._bar.n:
            self._bar.update(position - self._bar.n)


SILENT = RunProgress(enabled=False)
