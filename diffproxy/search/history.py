"""A search's history: one typed record per step or evaluation, each with the seconds since the search began.

The optimiser's stages and the mask fitter write the same record, so the time a search took to
reach a loss is read the same way for all of them: the ours-vs-CMA-ES comparisons depend on that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Literal, Mapping, get_args

from ..errors import CheckpointError

RecordKind = Literal["real", "proxy", "exact"]   # what scored the record: the real generator, a proxy, a torch render
Reading = Literal["loss", "best"]
CORE = ("step", "seconds", "phase", "kind", "loss", "best")


@dataclass(frozen=True)
class HistoryRecord:
    """One step or evaluation: its loss, the best loss so far, and the loss's terms.

    `loss` is this record's loss (an Adam step's total, a CMA-ES generation's lowest, a real
    evaluation's), `best` the lowest loss so far that is comparable with the final result (None
    where the search does not track one: an Adam stage's best is its summary's). `terms` holds the
    loss's parts or figures (feature, style, colour; iou, coverage_error), flat beside the core
    fields in `to_json`.
    """

    step: int
    seconds: float
    loss: float | None
    best: float | None = None
    phase: str = ""
    kind: RecordKind = "real"
    terms: Mapping[str, float | None] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"step": self.step, "seconds": self.seconds, "phase": self.phase, "kind": self.kind,
                "loss": self.loss, "best": self.best, **self.terms}

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> HistoryRecord:
        """A record read back from a run folder; `CheckpointError` for one that is not a history record.

        Run folders written before the one format kept the optimiser's loss under "total" and no
        phase or kind; those are read as they were meant.
        """
        doc = dict(doc)
        if "loss" not in doc and "total" in doc:
            doc["loss"] = doc.pop("total")
        try:
            kind = doc.get("kind", "real")
            if kind not in get_args(RecordKind):
                raise ValueError(f"unknown kind {kind!r}")
            return cls(int(doc["step"]), float(doc["seconds"]), _number(doc["loss"]), _number(doc.get("best")),
                       str(doc.get("phase", "")), kind,
                       {k: _number(v) for k, v in doc.items() if k not in CORE})
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"a saved history record is unusable ({e!r} in {doc}); use --force to start "
                                  f"over") from None

    def value(self, reading: Reading) -> float | None:
        return self.loss if reading == "loss" else self.best


def _number(v: Any) -> float | None:
    return None if v is None or v == "" else float(v)


def records_to_json(history: Iterable[HistoryRecord]) -> list[dict[str, Any]]:
    return [r.to_json() for r in history]


def records_from_json(docs: Iterable[Mapping[str, Any]]) -> list[HistoryRecord]:
    return [HistoryRecord.from_json(d) for d in docs]


def time_to_reach(history: Iterable[HistoryRecord], goal: float, reading: Reading = "best") -> float:
    """Seconds of the first record whose `reading` (its loss, or the best so far) is at or below
    `goal` (inf if none is; records without that reading are passed over)."""
    return next((r.seconds for r in history if (v := r.value(reading)) is not None and v <= goal), math.inf)
