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

import dataclasses
import functools
import math
import time
from typing import Callable

import numpy as np
import torch

from ..graph import Graph, GraphParameters
from ..graph.model import GeneratorMode
from ..graph.placement import placement_candidates
from ..progress import SILENT, RunProgress
from ..search import ResumableCMA, coordinate_descent, joint_blocks, spec_values
from .adam_stage import AdamStage
from .init_search import init_search
from .method import Method, Plan, PlannedStage, RunContext
from .problem import Problem
from .summary import StageSummary

METHODS: dict[str, Method] = {}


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
        return _best_of(problem, [(start, functools.partial(
            _coordinate_descent, problem, radius=p.polish_radius, floats=p.polish_floats, sweeps=p.polish_sweeps,
            joint_limit=joint, progress=ctx.progress, res=p.polish_res, no_grid=no_grid))
            for start in starts for joint in p.polish_joint])

    units = (1 + p.polish_restart) * sum(_scan_renders(problem, p.polish_radius, p.polish_floats, p.polish_sweeps,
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


def _objective(problem: Problem, theta: GraphParameters, res: int | None = None) -> np.ndarray:
    """Stage II's loss for a batch of parameter sets (no gradients), one value per row, at `res`
    (None: the preset's resolution and scales)."""
    loss, res = problem.loss_at(res)
    with torch.no_grad():
        t = loss.terms(problem.render(theta, res), reduction="none")
    return problem.global_total(t).cpu().numpy()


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
                fs = _objective(problem, theta.replace(theta_g=xt[:, :pg], theta_f=xt[:, pg:]))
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


def _scan_blocks(theta: GraphParameters, radius: int | None, floats: int, joint_limit: int,
                 no_grid: frozenset[str] = frozenset()) -> tuple[list[list[int]], Callable[[int, float], np.ndarray]]:
    """The blocks of θ_g a coordinate descent scans from θ's values, and each column's candidates
    (no continuous values on the nodes in `no_grid`)."""
    specs = [r.spec for r in theta.refs_g]
    grids = [0 if r.node in no_grid else floats for r in theta.refs_g]

    def candidates(j: int, value: float) -> np.ndarray:
        return spec_values(specs[j], value, radius, grids[j])

    x0 = theta.theta_g.detach().cpu().double().numpy()
    sizes = [len(candidates(j, v)) for j, v in enumerate(x0)]
    return joint_blocks(specs, [r.node for r in theta.refs_g], sizes, joint_limit), candidates


def _scan_renders(problem: Problem, radius: int | None, floats: int, sweeps: int, joint_limit: int,
                  no_grid: frozenset[str] = frozenset()) -> int:
    """The renders a coordinate descent from the graph's current θ_g scores if it runs every sweep: its
    share of the progress bar (exact for whole-range scans; with a `radius`, counted at the current
    values)."""
    theta = problem.evaluator.parameters()
    blocks, candidates = _scan_blocks(theta, radius, floats, joint_limit, no_grid)
    x0 = theta.theta_g.detach().cpu().double().numpy()
    return 1 + sweeps * sum(math.prod(len(candidates(j, float(x0[j]))) for j in b) for b in blocks)


def _coordinate_descent(problem: Problem, theta: GraphParameters, radius: int | None, floats: int, sweeps: int,
                        joint_limit: int = 1, progress: RunProgress = SILENT,
                        res: int | None = None, no_grid: frozenset[str] = frozenset()) -> StageSummary:
    """Coordinate descent over θ_g with the real generators and the Stage II objective (at `res`), from
    θ's values: counts within `radius` (None: whole artist range; a node's counts jointly up to
    `joint_limit` combinations), `floats` values per continuous parameter (none on the nodes in
    `no_grid`). Writes the best θ_g to the graph."""
    problem.set_generator_mode("real")
    like = theta.theta_g.detach()
    blocks, candidates = _scan_blocks(theta, radius, floats, joint_limit, no_grid)

    def score(trial: np.ndarray) -> np.ndarray:
        t = torch.tensor(trial, dtype=like.dtype, device=like.device)
        b = problem.preset.init_batch
        losses = np.concatenate([_objective(problem, theta.replace(theta_g=t[i:i + b]), res)
                                 for i in range(0, len(t), b)])
        progress.update(len(trial))
        return losses

    x0 = like.cpu().double().numpy()
    t0 = time.perf_counter()
    initial = float(score(x0[None])[0])
    history = [{"step": 0, "seconds": 0.0, "total": initial}]

    def log(best: float) -> None:
        history.append({"step": len(history), "seconds": time.perf_counter() - t0, "total": best})
        progress.update(0, best=best)

    x, best, done = coordinate_descent(x0, blocks, candidates, score, initial, sweeps, log)
    theta.replace(theta_g=torch.tensor(x, dtype=like.dtype, device=like.device)).write_to(problem.graph)
    return StageSummary(best_loss=best, initial_loss=initial, steps=len(history) - 1,
                        seconds=time.perf_counter() - t0, sweeps=done, history=history)


def _best_of(problem: Problem, starts: list[tuple[Graph, Callable[[GraphParameters], StageSummary]]]
             ) -> StageSummary:
    """Run each search from its start graph's parameters and keep the lowest result in the graph.

    Why: a count that Stage II leaves at a harmonic (28 rows of alternating height for 14) is a local
    optimum that one-block moves cannot leave; Stage I's state (generators as the artist set them)
    is a second start that often lies in the right basin, and the joint and one-at-a-time scans
    take different paths from one start (each finds optima the other misses). History is
    best-so-far over the starts; `start_losses` and `best_start` follow the order of `starts`
    (in the polish: each start graph's joint scan, then its one-at-a-time scan).
    """
    best: tuple[StageSummary, dict] | None = None
    history: list[dict[str, float]] = []
    seconds, seen = 0.0, []
    for start, search in starts:
        for nid in problem.graph.order:
            problem.graph.set_params(nid, start.params(nid))
        theta = problem.evaluator.parameters()
        theta.project_()
        out = search(theta)
        floor = best[0].best_loss if best else math.inf
        history += [{**h, "step": len(history) + i, "seconds": seconds + h["seconds"], "total": min(h["total"], floor)}
                    for i, h in enumerate(out.history)]
        seconds += out.seconds
        if best is None or out.best_loss < best[0].best_loss:
            best = (dataclasses.replace(out, best_start=len(seen)),
                    {nid: dict(problem.graph.params(nid)) for nid in problem.graph.order})
        seen.append(out.best_loss)
    out, params = best
    for nid, values in params.items():
        problem.graph.set_params(nid, values)
    return dataclasses.replace(out, initial_loss=history[0]["total"], seconds=seconds, steps=len(history) - 1,
                               start_losses=seen, history=history)


@method("grid", needs_proxies=False, description="coordinate-descent grid search over the generator parameters "
        "between two filter stages (Li et al. 2023)")
def grid(ctx: RunContext) -> Plan:
    problem = ctx.problem
    p = problem.preset

    def search() -> StageSummary:
        theta = problem.evaluator.parameters()
        theta.project_()
        return _coordinate_descent(problem, theta, None, p.grid_values, p.grid_sweeps, progress=ctx.progress)

    return [_stage1(ctx), PlannedStage("grid", _scan_renders(problem, None, p.grid_values, p.grid_sweeps, 1), search),
            _stage3_real(ctx)]
