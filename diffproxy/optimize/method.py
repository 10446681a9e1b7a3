"""What a method is: a name, whether it needs the learned proxies, and the plan of stages it runs.

`methods.py` holds the definitions; everything that lists or checks methods (the CLI's `--method`
choices and help, the run's proxy check) reads them from its `METHODS`, so a new method is one
new definition there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, NamedTuple

if TYPE_CHECKING:
    from ..progress import RunProgress
    from .problem import Problem
    from ..graph import Graph
    from ..search import RunDir
    from .summary import StageSummary


@dataclass(frozen=True)
class RunContext:
    """What every stage of a run shares: the problem, the run folder, the progress bar, the seed and
    the time budget (CMA-ES: seconds; None: the preset's)."""

    problem: Problem
    run: RunDir
    progress: RunProgress
    seed: int
    time_budget: float | None = None

    def stage_graph(self, stage: str) -> Graph:
        """The graph as the finished `stage` left it (from the run folder)."""
        from ..graph import graph_from_json

        return graph_from_json(self.run.stage_document(stage), source=str(self.run.stage_path(stage)))


class PlannedStage(NamedTuple):
    """One stage of a plan: its name (its files in the run folder), its planned units (renders scored;
    seconds for CMA-ES), which size its share of the run's one progress bar, and the stage itself."""

    name: str
    units: float
    run: Callable[[], StageSummary]


Plan = list[PlannedStage]


@dataclass(frozen=True)
class Method:
    """An optimisation method: `plan` lays out its stages for one run (in run order)."""

    name: str
    needs_proxies: bool            # its init search and Stage II run through the learned proxies
    description: str               # one line, for `--help`
    plan: Callable[[RunContext], Plan]
