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

`ours` (the hybrid): Stage I; the init search with the real generators at a coarse scoring
resolution; Stage II through the proxies; a polish that scans each node's counts over their whole
range and the continuous parameters of its exact generator on a coarse grid, coarse to fine
(`_hybrid_polish`); then Stage III optimises the continuous generator parameters by Adam through the
exact generators together with the filters. Why: counts need a search (the loss over a count is a
needle), while continuous parameters have smooth basins that the exact gradients descend more
finely than a grid; the coarse grid is there so that a count is not scanned at continuous values it
would compensate for. A node whose generator has no exact version gets the polish's full
`polish_floats` grid and no gradient in Stage III.

Both the hybrid and `exact` finish every near-tied placement of their init search's rescan
(`_carry`): where a placement's count scan ends, scored at the preset's resolution (`full_loss`),
within `hybrid_carry_margin` (relative) of the lowest, the scan cannot tell which one the later
stages can fit, so each goes on through Stage II (the hybrid's) and the polish, from its scanned
result and its sample, and the lowest polish result is kept. The kept placement's sample is among
them whenever the margin is above 0, near tie or not.

`exact`: the hybrid without any learned proxy (no Stage II).

`match`: filters only (MATch). `cmaes`: gradient-free CMA-ES over every parameter with the real
generators. `grid`: proxy-free coordinate-descent grid search over the generator parameters
between two filter stages (Li et al. 2023).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch

from ..errors import CheckpointError
from ..graph import Graph, GraphParameters, Placement
from ..graph.model import GeneratorMode
from ..graph.placement import placement_candidates
from ..progress import RunProgress
from ..search import CMAProgress, run_cmaes
from .adam_stage import AdamStage
from .init_search import (ScannedPlacement, all_params, init_search, near_ties, placements_tried,
                          rescan_placements, search_renders, set_start)
from .method import Method, Plan, PlannedStage, RunContext
from .presets import OptimizePreset
from .problem import Problem
from .scan import CoarseFirst, Memo, best_of_starts, coordinate_scan, keep_lowest, scan_renders
from .summary import StageSummary

Search = Callable[[GraphParameters], StageSummary]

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


@dataclass(frozen=True)
class CountScans:
    """A polish's coordinate descents from one start (`coordinate_scan`), one per joint limit: counts
    within `radius` (None: their whole range), `floats` values per continuous parameter
    (`node_floats[node]` on the nodes it names), scored at `res` (`supersample`d or not). What the
    polish runs from each of its starts and the init search's placement rescan under each leading
    placement, so both search the counts alike; large blocks ranked `coarse`ly first (`CoarseFirst`)."""

    radius: int | None
    floats: int
    sweeps: int
    joints: tuple[int, ...]
    res: int | None
    node_floats: Mapping[str, int] | None = None
    supersample: bool = False
    coarse: CoarseFirst | None = None

    def searches(self, problem: Problem, progress: RunProgress, memo: Memo) -> list[Search]:
        return [functools.partial(coordinate_scan, problem, radius=self.radius, floats=self.floats,
                                  sweeps=self.sweeps, joint_limit=joint, progress=progress, res=self.res,
                                  node_floats=self.node_floats, supersample=self.supersample, memo=memo,
                                  coarse=self.coarse)
                for joint in self.joints]

    def renders(self, problem: Problem) -> int:
        """The renders of every scan from the graph's current θ_g (`scan_renders`)."""
        return sum(scan_renders(problem, self.radius, self.floats, self.sweeps, joint, self.node_floats)
                   for joint in self.joints)


def _polish_scans(problem: Problem) -> CountScans:
    """ours_polish's scans: counts (jointly and alone) and every continuous parameter on a grid, large
    blocks ranked at `polish_coarse_res` first where that is coarser than `polish_res`."""
    p = problem.preset
    coarser = p.polish_coarse_res and problem.loss_at(p.polish_coarse_res)[1] < problem.loss_at(p.polish_res)[1]
    return CountScans(p.polish_radius, p.polish_floats, p.polish_sweeps, p.polish_joint, p.polish_res,
                      coarse=CoarseFirst(p.polish_coarse_res, p.polish_confirm) if coarser else None)


def _wide_scans(problem: Problem) -> CountScans:
    """The hybrid polish's wide scans: whole-range counts and a coarse grid on the exact nodes'
    continuous parameters, at `hybrid_scan_res`, supersampled."""
    p = problem.preset
    return CountScans(None, p.polish_floats, p.hybrid_scan_sweeps, p.hybrid_joint, p.hybrid_scan_res,
                      {nid: p.hybrid_floats for nid in problem.exact_nodes()}, True)


@dataclass(frozen=True)
class Rescan:
    """The init search's placement rescan: the leading `placements` (`placement_rescan` or
    `hybrid_placement_rescan`) each get `scans` from their best sample."""

    scans: CountScans
    placements: int
    carry_margin: float = 0.0      # near-tied placements' starts the method finishes too (`near_ties`; 0: none)

    def count(self, p: OptimizePreset, tried: int) -> int:
        """How many placements it scans of the `tried`: none below 2 (nothing to choose between) or
        with the polish off."""
        n = min(self.placements, tried)
        return n if n >= 2 and p.polish_on else 0


def _search(ctx: RunContext, mode: GeneratorMode, res: int | None, rescan: Rescan | None) -> StageSummary:
    """Stage II's init search, its samples scored through the proxies or the real generators (drawn
    at the preset's resolution and scored at `res`, None: the preset's) under every placement of
    the preset, each placement's best `init_confirm` re-scored at the preset's resolution, then the
    leading placements rescanned (`rescan_placements`); the best θ_g and placement are written to
    the graph."""
    problem = ctx.problem
    p = problem.preset
    problem.set_generator_mode(mode)
    theta = problem.evaluator.parameters()
    theta.project_()
    if theta.theta_g.shape[-1] == 0:
        return StageSummary(stopped="no generator parameters")
    t0 = time.perf_counter()
    found = init_search(problem, theta, p.init_samples, p.init_batch, ctx.seed, ctx.progress,
                        placement_candidates(p.placement_repeats), res, True, p.init_confirm)
    leaders = found.leaders(rescan.count(p, len(found.scores))) if rescan else []
    if leaders:
        rescanned = _rescan(ctx, theta, leaders, rescan.scans)
        placement = problem.graph.placement(problem.graph.generator_nodes()[0])
    else:
        rescanned, placement = [], found.placement
        theta.replace(theta_g=found.theta_g).write_to(problem.graph)
        for nid in problem.graph.generator_nodes():
            problem.graph.set_placement(nid, placement)
    first = next(iter(found.scores.values()))
    margin = rescan.carry_margin if rescan else 0.0
    carried = [{**r.placement.to_json(), "start": start} for r, start in near_ties(rescanned, margin)]
    return StageSummary(best_loss=found.best_loss, initial_loss=found.initial_loss, samples=len(first) - 1,
                        placement=placement.to_json(), placements=len(found.scores),
                        confirmed=sum(map(len, found.confirmed.values())) or None,
                        rescanned=[{k: v for k, v in r.to_json().items() if k not in ("params", "sample")}
                                   for r in rescanned] or None,
                        carried=carried or None, seconds=time.perf_counter() - t0)


#: The run state's field holding the placement rescan's finished scans (`ScannedPlacement.to_json`).
RESCAN_STATE = "placement_rescan"


def _rescan(ctx: RunContext, theta: GraphParameters, leaders: Sequence[tuple[Placement, torch.Tensor, float]],
            scans: CountScans) -> list[ScannedPlacement]:
    """`rescan_placements` with `scans` from each leader's start, each finished scan saved in the
    run's state (atomically, with the run's key) and reused on resume. Why: the rescan is most of
    the hybrid's time (75 % on red_brick; docs/RESULTS.md), and it runs inside one stage."""
    problem, run = ctx.problem, ctx.run
    saved = [ScannedPlacement.from_json(doc) for doc in run.state.get(RESCAN_STATE, [])]
    done = list(saved)

    def save(result: ScannedPlacement) -> None:
        done.append(result)
        run.set(**{RESCAN_STATE: [r.to_json() for r in done]})

    def scan() -> StageSummary:
        return best_of_starts(problem, [(problem.graph.copy(), search)
                                        for search in scans.searches(problem, ctx.progress, {})])

    return rescan_placements(problem, theta, leaders, scan, saved, save,
                             reused=lambda: ctx.progress.update(scans.renders(problem)))


def _init_search(ctx: RunContext, mode: GeneratorMode, res: int | None, rescan: Rescan | None) -> PlannedStage:
    """The init search through `mode`, drawn at the preset's resolution and scored at `res` (None:
    the preset's), each placement's best `init_confirm` samples re-scored at the preset's, then
    the leading placements rescanned (None: not)."""
    problem = ctx.problem
    p = problem.preset
    placements = placement_candidates(p.placement_repeats)
    units = search_renders(problem, p.init_samples, placements, res, p.init_confirm)
    if rescan:
        units += rescan.count(p, len(placements_tried(problem, placements)[1])) * rescan.scans.renders(problem)
    return PlannedStage("init_search", units, lambda: _search(ctx, mode, res, rescan))


def _proxy_init_search(ctx: RunContext) -> PlannedStage:
    """The paper's init search, through the proxies, scored at `init_search_res`."""
    return _init_search(ctx, "proxy", ctx.problem.preset.init_search_res, None)


def _polish_init_search(ctx: RunContext) -> PlannedStage:
    """ours_polish's init search: the paper's, its leading `placement_rescan` placements rescanned
    with the polish's scans."""
    p = ctx.problem.preset
    return _init_search(ctx, "proxy", p.init_search_res, Rescan(_polish_scans(ctx.problem), p.placement_rescan))


def _hybrid_init_search(ctx: RunContext) -> PlannedStage:
    """The hybrid's init search: the real generators (exact, and cheaper than the proxies: per
    sample a sixth of a 64² proxy render's time here), scored at `hybrid_search_res`. Why the
    re-scoring at the preset's resolution: scored at 32² alone, on red_brick's first recovery target
    this chose the pattern repeated twice where the proxies' search at 64² kept it once, and no
    later stage changes a placement (docs/RESULTS.md); the leading placements are rescanned with
    the polish's wide scans (`hybrid_placement_rescan` of them)."""
    return _init_search(ctx, "real", ctx.problem.preset.hybrid_search_res, _hybrid_rescan(ctx.problem))


def _hybrid_rescan(problem: Problem) -> Rescan:
    """The hybrid's placement rescan: the polish's wide scans under `hybrid_placement_rescan` leaders,
    the near ties within `hybrid_carry_margin` carried."""
    p = problem.preset
    return Rescan(_wide_scans(problem), p.hybrid_placement_rescan, p.hybrid_carry_margin)


#: The run state's field holding the carried starts finished so far (`_carry`).
CARRY_STATE = "carried_starts"


def _carry(ctx: RunContext, through_stage2: bool) -> PlannedStage:
    """Finish every start the init search carried (`init_search.near_ties`: near-tied placements,
    each from its scanned result and its sample) through Stage II (`through_stage2`) and the hybrid
    polish, as the kept one was, and leave the graph at the lowest polish result of them all. Each
    finished start is saved in the run's state and reused on resume, like the rescan's scans. Its
    planned share of the progress bar is the most starts the rescan could carry (both starts of every
    rescanned placement, less the kept result), so the bar moves with each; fewer carried, it jumps
    to the stage's end when the stage ends.

    Why after the polish: on paving_stones the polish's result ranked the five finished starts as
    their final losses did, and neither the rescan's full-resolution losses nor Stage II's did
    (docs/RESULTS.md)."""
    problem, run = ctx.problem, ctx.run
    p = problem.preset

    def carry() -> StageSummary:
        search = run.done("init_search") or {}
        todo = search.get("carried") or []
        if not todo:
            return StageSummary(stopped="no near-tied placement")
        t0 = time.perf_counter()
        scanned = {(r.placement.rotate, r.placement.repeat): r
                   for r in map(ScannedPlacement.from_json, run.state.get(RESCAN_STATE, []))}
        main = {**search["placement"], "start": "scanned", "loss": run.done("polish")["best_loss"]}
        first = problem.graph.generator_nodes()[0]
        kept = (main["loss"], problem.graph.placement(first), all_params(problem))
        done = {_carry_key(d): d for d in run.state.get(CARRY_STATE, [])}
        finished = [main]
        for k, branch in enumerate(todo, 1):
            key = _carry_key(branch)
            if key not in done:
                if key[:2] not in scanned:
                    raise CheckpointError(f"run.json carries placement {key[:2]} but holds no rescan result for "
                                          "it; use --force to start over")
                origin = scanned[key[:2]]
                set_start(problem, origin.placement, origin.start_params(branch["start"]))
                stage2 = _stage2(ctx, f"carry{k}_stage2")
                if through_stage2:
                    stage2.run()
                loss = _hybrid_polish(ctx).run().best_loss
                done[key] = {**branch, "loss": loss, "params": all_params(problem)}
                run.set(**{CARRY_STATE: list(done.values())})
                run.checkpoint(stage2.name).unlink(missing_ok=True)
            finished.append({q: v for q, v in done[key].items() if q != "params"})
            if done[key]["loss"] < kept[0]:
                kept = (done[key]["loss"], scanned[key[:2]].placement, done[key]["params"])
        loss, placement, params = kept
        set_start(problem, placement, params)
        return StageSummary(best_loss=loss, initial_loss=main["loss"], placement=placement.to_json(),
                            carried=finished, seconds=time.perf_counter() - t0)

    rescan = _hybrid_rescan(problem)
    scanned_count = rescan.count(p, len(placements_tried(problem, placement_candidates(p.placement_repeats))[1]))
    carries = rescan.carry_margin > 0 and scanned_count > 0
    most = 2 * scanned_count - 1 if carries else 0    # every placement from both starts, less the kept result
    units = most * ((_stage2(ctx).units if through_stage2 else 0) + _hybrid_polish(ctx).units)
    return PlannedStage("carry", units, carry)


def _carry_key(doc: Mapping[str, Any]) -> tuple[int, int, str]:
    """A carried start's placement and start kind, as run.json holds them (`CheckpointError` if not)."""
    try:
        return int(doc["rotate"]), int(doc["repeat"]), str(doc["start"])
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"run.json holds an unusable carried start ({e!r} in {doc}); "
                              "use --force to start over") from None


def _polish(ctx: RunContext) -> PlannedStage:
    """ours_polish's real-generator coordinate descent from the current graph and Stage I's state,
    the lowest kept."""
    problem = ctx.problem
    p = problem.preset
    on = p.polish_on
    scans = _polish_scans(problem)

    def polish() -> StageSummary:
        if not on:
            return StageSummary(stopped="off in this preset")
        memo: Memo = {}
        return best_of_starts(problem, [(start, search) for start in _polish_starts(ctx)
                                        for search in scans.searches(problem, ctx.progress, memo)])

    units = (1 + p.polish_restart) * scans.renders(problem) if on else 0
    return PlannedStage("polish", units, polish)


def _polish_starts(ctx: RunContext) -> list[Graph]:
    """The polish's start graphs: the current one, and Stage I's state if the preset restarts."""
    return [ctx.problem.graph.copy()] + ([ctx.stage_graph("stage1")] if ctx.problem.preset.polish_restart else [])


def _hybrid_polish(ctx: RunContext) -> PlannedStage:
    """The hybrid's polish, coarse to fine, real generators, Stage II's objective.

    First a *wide* scan from each start (`_polish_starts`) at `hybrid_scan_res` (supersampled:
    `Problem.render_scored_at`): each node's counts over their whole artist range (jointly up to
    each `hybrid_joint` limit) and every continuous parameter of a node with an exact generator on
    a coarse `hybrid_floats`-point grid (other nodes: `polish_floats`), `hybrid_scan_sweeps`
    sweeps; the lowest start kept. Then a *local* scan at the preset's resolution from the lowest
    there of the wide scan's result and the starts (so the polish never ends above where it
    began): the counts within ±`hybrid_local_radius` jointly, no continuous grid, up to
    `hybrid_local_sweeps` sweeps.

    Why the coarse grid: a count scan at Stage II's continuous values lets a count compensate for
    them (red_brick: truth 5 × 14, Stage II 5 × 8, a count-only scan 12 × 10) and Stage III's
    gradients cannot move a count back; a few values per continuous parameter let the scan reach
    the right basin, and Stage III's exact gradients refine within it. Why coarse to fine: ranking
    hundreds of count combinations needs fewer pixels than fitting (the 32² loss costs a quarter of
    the 64² one), and the local scan at full resolution corrects a ranking the coarse one got wrong
    between neighbouring counts. The stage's history and losses are the local scan's; `wide`
    summarises the first.
    """
    problem = ctx.problem
    p = problem.preset
    on = p.polish_on
    scans = _wide_scans(problem)
    local_joint = max(p.hybrid_joint)

    def polish() -> StageSummary:
        if not on:
            return StageSummary(stopped="off in this preset")
        starts, memo = _polish_starts(ctx), {}
        wide = best_of_starts(problem, [(start, search) for start in starts
                                        for search in scans.searches(problem, ctx.progress, memo)])
        keep_lowest(problem, [problem.graph.copy(), *starts])
        theta = problem.evaluator.parameters()
        theta.project_()
        local = coordinate_scan(problem, theta, p.hybrid_local_radius, 0, p.hybrid_local_sweeps, local_joint,
                                ctx.progress)
        return dataclasses.replace(local, seconds=wide.seconds + local.seconds, wide=wide.without_history())

    units = ((1 + p.polish_restart) * scans.renders(problem)
             + scan_renders(problem, p.hybrid_local_radius, 0, p.hybrid_local_sweeps, local_joint)) if on else 0
    return PlannedStage("polish", units, polish)


def _stage1(ctx: RunContext) -> PlannedStage:
    """Stage I: the filters on the style loss, the generators as the artist set them."""
    p = ctx.problem.preset
    return AdamStage(name="stage1", mode="real", moves="filters", loss="style", steps=p.stage1_steps,
                     lr=p.lr_filters, optional=True).planned(ctx)


def _stage2(ctx: RunContext, name: str = "stage2") -> PlannedStage:
    """Stage II: every parameter through the proxies on the global loss, the rate halving (the nodes a
    noise source feeds held where the preset says so: `noise_hold.py`)."""
    p = ctx.problem.preset
    return AdamStage(name=name, mode="proxy", moves="generators_and_filters", loss="global",
                     steps=p.stage2_steps, lr=p.lr_global, halve_every=p.halve_every,
                     hold_noise=p.hold_noise_in_proxy_stages).planned(ctx)


def _stage3_real(ctx: RunContext) -> PlannedStage:
    """The paper's Stage III: the filters alone, the real generators at Stage II's θ_g."""
    p = ctx.problem.preset
    return AdamStage(name="stage3", mode="real", moves="filters", loss="style", steps=p.stage3_steps,
                     lr=p.lr_filters).planned(ctx)


def _stage3_exact(ctx: RunContext) -> PlannedStage:
    """Stage III through the exact generators: the filters and the continuous θ_g together, on the
    preset's `exact_loss` ("style" by default: on red_brick it ended at style 0.034 where "global",
    Stage II's objective, ended at 0.056, at a cost in feature loss; docs/RESULTS.md).
    Counts get no gradient and stay as the search left them. A graph without any exact generator
    gets the paper's Stage III (filters only)."""
    p = ctx.problem.preset
    if not ctx.problem.exact_nodes():
        return _stage3_real(ctx)
    return AdamStage(name="stage3", mode="exact", moves="generators_and_filters", loss=p.exact_loss,
                     steps=p.stage3_steps, lr=p.lr_filters, lr_generators=p.lr_exact).planned(ctx)


@method("ours", needs_proxies=True, description="the hybrid: counts by real-generator search, Stage II through "
        "the proxies and coarse-to-fine scans, continuous generator parameters through the exact generators")
def ours(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _hybrid_init_search(ctx), _stage2(ctx), _hybrid_polish(ctx), _carry(ctx, True),
            _stage3_exact(ctx)]


@method("ours_paper", needs_proxies=True, description="the paper's three stages through the proxies")
def ours_paper(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _proxy_init_search(ctx), _stage2(ctx), _stage3_real(ctx)]


@method("ours_polish", needs_proxies=True,
        description="the paper's three stages plus the real-generator polish between II and III")
def ours_polish(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _polish_init_search(ctx), _stage2(ctx), _polish(ctx), _stage3_real(ctx)]


@method("exact", needs_proxies=False, description="the hybrid without proxies (search and scans with the real "
        "generators, Stage III through the exact ones)")
def exact(ctx: RunContext) -> Plan:
    return [_stage1(ctx), _hybrid_init_search(ctx), _hybrid_polish(ctx), _carry(ctx, False), _stage3_exact(ctx)]


@method("match", needs_proxies=False, description="filters only (MATch)")
def match(ctx: RunContext) -> Plan:
    p = ctx.problem.preset
    return [AdamStage(name="match", mode="real", moves="filters", loss="style",
                      steps=p.stage1_steps + p.stage2_steps + p.stage3_steps, lr=p.lr_filters).planned(ctx)]


CMA_SAVE_SECONDS = 5.0   # the least time between two checkpoints of the CMA-ES state


@method("cmaes", needs_proxies=False, description="gradient-free CMA-ES over every parameter on the real generators")
def cmaes(ctx: RunContext) -> Plan:
    """CMA-ES (`search.run_cmaes`) over every parameter with the real generators for the run's time
    budget in all.

    The search's progress (`CMAProgress`) and the seconds spent are saved in the run's state every
    few seconds and on Ctrl-C, so `--resume` continues the same strategy with the budget left.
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
            search, spent = CMAProgress.from_json(saved), saved["seconds"]
        else:
            x0 = torch.cat([theta.theta_g, theta.theta_f]).detach().cpu().double().numpy()
            search, spent = CMAProgress.start(x0, ctx.seed), 0.0
        t0 = time.perf_counter() - spent
        progress.update(spent)                  # a resumed stage's bar starts where it was left
        shown, saved_at = [spent], [time.perf_counter()]

        def clock() -> float:
            return time.perf_counter() - t0

        def evaluate(xs: np.ndarray) -> torch.Tensor:
            xt = torch.tensor(xs, dtype=theta.theta_g.dtype, device=theta.theta_g.device)
            return problem.objective(theta.replace(theta_g=xt[:, :pg], theta_f=xt[:, pg:]))

        def report(p: CMAProgress) -> None:
            progress.update(p.history[-1].seconds - shown[0], best=p.best_f)
            shown[0] = p.history[-1].seconds

        def save(p: CMAProgress, now: bool) -> None:
            if now or time.perf_counter() - saved_at[0] >= CMA_SAVE_SECONDS:
                run.set(cmaes_progress={**p.to_json(), "seconds": clock()})
                saved_at[0] = time.perf_counter()

        search = run_cmaes(evaluate, search, clock, budget, save, after_generation=report)
        xb = torch.tensor(search.best_x, dtype=theta.theta_g.dtype)
        theta.replace(theta_g=xb[:pg], theta_f=xb[pg:]).write_to(problem.graph)
        history = search.history
        return StageSummary(best_loss=search.best_f, initial_loss=history[0].loss if history else math.nan,
                            steps=len(history), seconds=clock(), evaluations=search.strategy.evaluations,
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
