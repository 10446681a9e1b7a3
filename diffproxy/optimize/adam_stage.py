"""A gradient stage of a method, described by a typed record, and running it on a `Problem`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..graph import GraphParameters
from ..graph.model import GeneratorMode
from ..search import FileStore, run_adam
from .method import PlannedStage, RunContext
from .noise_hold import hold_gradients, noise_fed_nodes
from .problem import Problem
from .summary import StageSummary

# Which parameters a stage moves: θ_f (the filters) alone, or θ_g (the generators) and θ_f.
ParamGroups = Literal["filters", "generators_and_filters"]
# Which loss: "style" (Stages I and III: multi-scale Gram + γ·colour) or "global" (Stage II's
# feature + α·style + γ·colour).
StageLoss = Literal["style", "global"]


@dataclass(frozen=True, kw_only=True)
class AdamStage:
    """One Adam stage: what it moves, through which generators, on which loss, for how long, how fast."""

    name: str                        # its files in the run folder and its row in the report
    mode: GeneratorMode              # the generators it renders with ("exact": real where none exists)
    moves: ParamGroups
    loss: StageLoss
    steps: int
    lr: float                        # every group's rate, or θ_f's when `lr_generators` is set
    lr_generators: float | None = None
    halve_every: int | None = None   # the rates halve every this many steps (None: constant)
    optional: bool = False           # finding nothing better than its start is expected (the summary says skipped)
    hold_noise: bool = False         # the nodes a noise source feeds keep their values (noise_hold.py)

    def planned(self, ctx: RunContext) -> PlannedStage:
        """This stage in a plan: one unit per evaluation (steps + the final one)."""
        return PlannedStage(self.name, self.steps + 1, lambda: run_adam_stage(ctx, self))


def _write_back(problem: Problem, theta: GraphParameters, moves: ParamGroups) -> None:
    """Store the optimised group(s) in the graph; untouched parameters keep their exact values."""
    moved = {(r.node, r.name) for r in (theta.refs_f if moves == "filters" else theta.refs_f + theta.refs_g)}
    for node, values in theta.to_raw().items():
        problem.graph.set_params(node, {k: v for k, v in values.items() if (node, k) in moved})


def run_adam_stage(ctx: RunContext, stage: AdamStage) -> StageSummary:
    """Run `stage` from the graph's current parameters and write the moved ones back to the graph."""
    problem = ctx.problem
    problem.set_generator_mode(stage.mode)
    theta = problem.evaluator.parameters()
    theta.project_()
    lr_g = stage.lr if stage.lr_generators is None else stage.lr_generators
    pairs = ([(theta.theta_g, lr_g)] if stage.moves == "generators_and_filters" else []) + [(theta.theta_f, stage.lr)]
    pairs = [(t, r) for t, r in pairs if t.shape[-1] > 0]
    if not pairs or stage.steps <= 0:
        return StageSummary(stopped="nothing to optimise")
    fn = problem.style_loss if stage.loss == "style" else problem.global_loss
    rates = stage.lr if stage.lr_generators is None else [r for _, r in pairs]
    hold = hold_gradients(theta, noise_fed_nodes(problem.graph)) if stage.hold_noise else None
    result = run_adam(stage.name, [t for t, _ in pairs], lambda: fn(theta), theta.project_, stage.steps, rates,
                      stage.halve_every, FileStore(ctx.run.checkpoint(stage.name), problem.preset.checkpoint_every),
                      ctx.progress, mask_gradients=hold, kind=stage.mode)
    _write_back(problem, theta, stage.moves)
    return StageSummary(best_loss=result.best_loss, initial_loss=result.initial_loss, steps=result.steps_run,
                        seconds=result.seconds, stopped=result.stopped, history=result.history,
                        skipped=stage.optional and not result.best_loss < result.initial_loss,
                        nan_steps=result.skipped)
