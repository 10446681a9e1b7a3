"""The optimisation methods, each a sequence of stages over one `Problem`.

`ours_paper`: the paper's three stages (Stage I filters → init search + Stage II through the
proxies → Stage III real generators, filters only).

`ours_polish`: ours_paper with a *polish* between II and III, a coordinate descent over the
generator parameters scored with the real generators: each node's counts jointly (their whole
artist range, or within ±`polish_radius`) and again one at a time, each continuous one over a
coarse grid, from Stage II's rounded result and from Stage I's state, the best kept. Why: Adam
cannot cross from one integer's basin to another's, so a count Stage II leaves wrong stays wrong
through Stage III, while the real generator tells the few hundred count combinations apart at the
cost of as many renders.

`ours` (the hybrid): counts as in ours_polish (init search, Stage II, the polish's count scans),
then Stage III optimises the continuous generator parameters by Adam through the exact generators
together with the filters, so the polish no longer grids them. Why: counts need a search (the loss
over a count is a needle), while continuous parameters have smooth basins that the exact
gradients descend more finely than an 11-point grid. A node whose generator has no exact version
falls back to ours_polish's treatment: real generator, continuous parameters on the polish grid,
filters only in Stage III.

`exact`: the hybrid without any learned proxy (init search and scans with the real generators,
then Stage III through the exact ones).

`match`: filters only (MATch). `cmaes`: gradient-free CMA-ES over every parameter with the real
generators. `grid`: proxy-free coordinate-descent grid search over the generator parameters
between two filter stages (Li et al. 2023).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Callable

import numpy as np
import torch

from ..graph.model import GeneratorMode
from ..graph.placement import placement_candidates
from ..search import ResumableCMA
from .adam_stage import AdamStage
from .init_search import init_search
from .method import Method, Plan, PlannedStage, RunContext
from .scan import best_of_starts, coordinate_scan, scan_renders
from .summary import StageSummary

METHODS: dict[str, Method] = {}
# What `optimize`, `demo` and `batch` run unless told otherwise: the method with the best measured
# recovery (docs/RESULTS.md). The hybrid `ours` is the design, but on every target measured
# so far it trails ours_polish in loss and integers, so it is not yet the default.
DEFAULT_METHOD = "ours_polish"


def method(name: str, *, needs_proxies: bool, description: str) -> Callable[[Callable[[RunContext], Plan]], Method]:
    """Define a method by its plan function and register it under `name`."""
    def define(plan: Callable[[RunContext], Plan]) -> Method:
        METHODS[name] = Method(name, needs_proxies, description, plan)
        return METHODS[name]
    return define


def _search(ctx: RunContext, mode: GeneratorMode) -> StageSummary:
    """Stage II's init search, its samples scored through the proxies or the real generators under
    every placement of the preset; the best θ_g and placement are written to the graph."""
    problem = ctx.problem
    p = problem.preset
    problem.set_generator_mode(mode)
    theta = problem.evaluator.parameters()
    theta.project_()
    if theta.theta_g.shape[-1] == 0:
        return StageSummary(stopped="no generator parameters")
    t0 = time.perf_counter()
    found = init_search(problem, theta, p.init_samples, p.init_batch, ctx.seed, ctx.progress,
                        placement_candidates(p.placement_repeats))
    theta.replace(theta_g=found.theta_g).write_to(problem.graph)
    for nid in problem.graph.generator_nodes():
        problem.graph.set_placement(nid, found.placement)
    first = next(iter(found.scores.values()))
    return StageSummary(best_loss=found.best_loss, initial_loss=first[0], samples=len(first) - 1,
                        placement=found.placement.to_json(), placements=len(found.scores),
                        seconds=time.perf_counter() - t0)


def _init_search(ctx: RunContext, mode: GeneratorMode) -> PlannedStage:
    p = ctx.problem.preset
    units = (p.init_samples + 1) * max(1, len(placement_candidates(p.placement_repeats)))
    return PlannedStage("init_search", units, lambda: _search(ctx, mode))


def _polish(ctx: RunContext, no_grid: frozenset[str] = frozenset()) -> PlannedStage:
    """The real-generator coordinate descent from the current graph and Stage I's state, the lowest kept;
    the continuous parameters of the nodes in `no_grid` are left to Stage III's gradients."""
    problem = ctx.problem
    p = problem.preset
    on = p.polish_radius != 0 and p.polish_sweeps > 0

    def polish() -> StageSummary:
        if not on:
            return StageSummary(stopped="off in this preset")
        starts = [problem.graph.copy()] + ([ctx.stage_graph("stage1")] if p.polish_restart else [])
        return best_of_starts(problem, [(start, functools.partial(
            coordinate_scan, problem, radius=p.polish_radius, floats=p.polish_floats, sweeps=p.polish_sweeps,
            joint_limit=joint, progress=ctx.progress, res=p.polish_res, no_grid=no_grid))
            for start in starts for joint in p.polish_joint])

    units = (1 + p.polish_restart) * sum(scan_renders(problem, p.polish_radius, p.polish_floats, p.polish_sweeps,
                                                       joint, no_grid) for joint in p.polish_joint) if on else 0
    return PlannedStage("polish", units, polish)


def _stage1(ctx: RunContext) -> PlannedStage:
    """Stage I: the filters on the style loss, the generators as the artist set them."""
    p = ctx.problem.preset
    return AdamStage(name="stage1", mode="real", moves="filters", loss="style", steps=p.stage1_steps,
                     lr=p.lr_filters, optional=True).planned(ctx)


def _stage2(ctx: RunContext) -> PlannedStage:
    """Stage II: every parameter through the proxies on the global loss, the rate halving."""
    p = ctx.problem.preset
    return AdamStage(name="stage2", mode="proxy", moves="generators_and_filters", loss="global",
                     steps=p.stage2_steps, lr=p.lr_global, halve_every=p.halve_every).planned(ctx)


def _stage3_real(ctx: RunContext) -> PlannedStage:
    """The paper's Stage III: the filters alone, the real generators at Stage II's θ_g."""
    p = ctx.problem.preset
    return AdamStage(name="stage3", mode="real", moves="filters", loss="style", steps=p.stage3_steps,
                     lr=p.lr_filters).planned(ctx)


def _stage3_exact(ctx: RunContext) -> PlannedStage:
    """Stage III through the exact generators: the filters and the continuous θ_g together, on the
    preset's `exact_loss` (default Stage II's objective, feature + α·style: the structure a generator
    parameter moves is what the feature term sees). Counts get no gradient and stay as the search
    left them. A graph without any exact generator gets the paper's Stage III, so the hybrid is then
    exactly ours_polish."""
    p = ctx.problem.preset
    if not ctx.problem.exact_nodes():
        return _stage3_real(ctx)
    return AdamStage(name="stage3", mode="exact", moves="generators_and_filters", loss=p.exact_loss,
                     steps=p.stage3_steps, lr=p.lr_filters, lr_generators=p.lr_exact).planned(ctx)


@method("ours", needs_proxies=True, description="the hybrid: counts by proxy search and real-generator scans, "
        "continuous generator parameters through the exact generators")
def ours(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _init_search(ctx, "proxy"), _stage2(ctx), _polish(ctx, no_grid=ctx.problem.exact_nodes()),
            _stage3_exact(ctx)]


@method("ours_paper", needs_proxies=True, description="the paper's three stages through the proxies")
def ours_paper(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _init_search(ctx, "proxy"), _stage2(ctx), _stage3_real(ctx)]


@method("ours_polish", needs_proxies=True,
        description="the paper's three stages plus the real-generator polish between II and III")
def ours_polish(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _init_search(ctx, "proxy"), _stage2(ctx), _polish(ctx), _stage3_real(ctx)]


@method("exact", needs_proxies=False, description="the hybrid without proxies (search and scans with the real "
        "generators, Stage III through the exact ones)")
def exact(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _init_search(ctx, "real"), _polish(ctx, no_grid=ctx.problem.exact_nodes()),
            _stage3_exact(ctx)]


@method("match", needs_proxies=False, description="filters only (MATch)")
def match(ctx: RunContext) -> Plan:
    p = ctx.problem.preset
    return [AdamStage(name="match", mode="real", moves="filters", loss="style",
                      steps=p.stage1_steps + p.stage2_steps + p.stage3_steps, lr=p.lr_filters).planned(ctx)]


CMA_SAVE_SECONDS = 5.0   # the least time between two checkpoints of the CMA-ES state


@method("cmaes", needs_proxies=False, description="gradient-free CMA-ES over every parameter on the real generators")
def cmaes(ctx: RunContext) -> Plan:
    """CMA-ES over every parameter with the real generators for the run's time budget in all.

    The strategy, the best point, the history and the seconds spent are saved in the run's state
    every few seconds and on Ctrl-C, so `--resume` continues the same strategy with the budget left.
    """
    problem, run, progress = ctx.problem, ctx.run, ctx.progress
    budget = float(ctx.time_budget or problem.preset.cmaes_seconds)

    def stage() -> StageSummary:
        problem.set_generator_mode("real")
        theta = problem.evaluator.parameters()
        theta.project_()
        pg = theta.theta_g.shape[-1]
        saved = run.state.get("cmaes_progress")
        if saved is not None:
            es, best_x, best_f = ResumableCMA.restore(saved["cma"]), np.array(saved["best_x"]), saved["best_f"]
            history, spent = saved["history"], saved["seconds"]
        else:
            x0 = torch.cat([theta.theta_g, theta.theta_f]).detach().cpu().double().numpy()
            es, best_x, best_f, history, spent = ResumableCMA(x0, ctx.seed + 1), x0, math.inf, [], 0.0
        t0 = time.perf_counter() - spent
        progress.update(spent)                  # a resumed stage's bar starts where it was left

        def save() -> None:
            run.set(cmaes_progress={"cma": es.state(), "best_x": np.asarray(best_x).tolist(), "best_f": best_f,
                                    "history": history, "seconds": time.perf_counter() - t0})

        saved_at, shown = time.perf_counter(), spent
        try:
            while time.perf_counter() - t0 < budget and not es.stop():
                xs = es.ask()
                xt = torch.tensor(xs, dtype=theta.theta_g.dtype, device=theta.theta_g.device)
                fs = problem.objective(theta.replace(theta_g=xt[:, :pg], theta_f=xt[:, pg:]))
                es.tell(xs, fs.tolist())
                if fs.min() < best_f:
                    best_f, best_x = float(fs.min()), xs[int(fs.argmin())]
                seconds = time.perf_counter() - t0
                progress.update(seconds - shown, best=best_f)
                shown = seconds
                history.append({"step": len(history), "seconds": seconds, "total": best_f})
                if time.perf_counter() - saved_at >= CMA_SAVE_SECONDS:
                    save()
                    saved_at = time.perf_counter()
        except KeyboardInterrupt:
            save()
            raise
        xb = torch.tensor(best_x, dtype=theta.theta_g.dtype)
        theta.replace(theta_g=xb[:pg], theta_f=xb[pg:]).write_to(problem.graph)
        return StageSummary(best_loss=best_f, initial_loss=history[0]["total"] if history else math.nan,
                            steps=len(history), seconds=time.perf_counter() - t0, evaluations=es.evaluations,
                            history=history)

    return [PlannedStage("cmaes", budget, stage)]


@method("grid", needs_proxies=False, description="coordinate-descent grid search over the generator parameters "
        "between two filter stages (Li et al. 2023)")
def grid(ctx: RunContext) -> Plan:
    problem = ctx.problem
    p = problem.preset

    def search() -> StageSummary:
        theta = problem.evaluator.parameters()
        theta.project_()
        return coordinate_scan(problem, theta, None, p.grid_values, p.grid_sweeps, progress=ctx.progress)

    return [_stage1(ctx), PlannedStage("grid", scan_renders(problem, None, p.grid_values, p.grid_sweeps, 1), search),
            _stage3_real(ctx)]
