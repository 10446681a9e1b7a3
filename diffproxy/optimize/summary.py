"""What a finished stage reports: one typed record, kept in the run folder and in `result.json`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from ..search.history import HistoryRecord, records_from_json, records_to_json

# The fields written for every stage; the extras below them only by the stages that know them.
CORE_FIELDS = ("best_loss", "initial_loss", "steps", "seconds", "stopped", "history")


@dataclass
class StageSummary:
    """A stage's losses, length and timing, and the extras of its kind (None: not this kind of stage).

    `history` is one `HistoryRecord` per step, generation or improvement. The init search's
    `best_loss` and `initial_loss` are its sample search's scoring (the best sample, under the
    placement that won there); after a rescan each leading placement's losses after its count scan,
    as the scan scored them (`loss`) and at the preset's resolution (`full_loss`, the lowest kept),
    are its entry in `rescanned`.
    """

    best_loss: float = math.nan
    initial_loss: float = math.nan
    steps: int = 0
    seconds: float = 0.0
    stopped: str = ""                       # why it ended early: "nan", "interrupted", "off in this preset", …
    history: list[HistoryRecord] = field(default_factory=list)
    # Adam stages
    skipped: bool | None = None             # an optional stage that found nothing better than its start
    nan_steps: list[int] | None = None      # steps whose loss or gradient was NaN/Inf
    # the init search (`placement` the carry's too)
    samples: int | None = None              # prior samples scored per placement (the start not counted)
    placement: dict[str, int] | None = None  # the placement the stage kept: the init search's best sample's or
                                            # best rescanned, which a carry's kept start can replace
    placements: int | None = None           # placements tried
    confirmed: int | None = None            # samples (and the start) re-scored at the preset's resolution
    rescanned: list[dict[str, Any]] | None = None  # the leading placements, each one's losses after its count scan
    carried: list[dict[str, Any]] | None = None  # near-tied placements' starts finished too (`near_ties`); the
                                            # hybrid's carry stage: every start finished, with its polish loss
    # coordinate descents (polish, grid)
    sweeps: int | None = None
    start_losses: list[float] | None = None  # each start's best, in the order the starts ran
    best_start: int | None = None
    wide: dict[str, Any] | None = None      # the hybrid polish's wide scan, before its local one
    # CMA-ES
    evaluations: int | None = None

    def to_json(self) -> dict[str, Any]:
        """The core fields and the extras this stage set."""
        out = {k: getattr(self, k) for k in CORE_FIELDS} | {"history": records_to_json(self.history)}
        return out | {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                      if f.name not in CORE_FIELDS and getattr(self, f.name) is not None}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> StageSummary:
        """A summary read back from the run folder (keys it does not know, like the stage's name, ignored)."""
        known = {f.name for f in dataclasses.fields(cls)}
        fields = {k: v for k, v in doc.items() if k in known}
        return cls(**fields | {"history": records_from_json(fields.get("history", []))})

    def without_history(self) -> dict[str, Any]:
        """`to_json` less the per-step history (`loss_history.csv` holds that)."""
        return {k: v for k, v in self.to_json().items() if k != "history"}

    @property
    def note(self) -> str:
        """Why the stage stopped, and the steps it skipped because their loss or gradient was NaN/Inf."""
        notes = ["skipped" if self.skipped else self.stopped]
        if self.nan_steps:
            notes.append(f"{len(self.nan_steps)} NaN/Inf step(s) skipped: {self.nan_steps}")
        return "; ".join(n for n in notes if n)
