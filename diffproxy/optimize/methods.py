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
from typing import Any, Callable, Literal

import numpy as np
import torch

from ..cma_search import ResumableCMA
from ..coordinate_descent import coordinate_descent, joint_blocks, spec_values
from ..graph import Graph, GraphParameters
from ..graph.model import GeneratorMode
from ..graph.placement import placement_candidates
from ..progress import SILENT, RunProgress
from .init_search import init_search
from .problem import Problem
from .rundir import RunDir
from .stage import run_stage

# A method's plan: (stage name, planned units, the stage) in run order. The units (renders scored;
# seconds for CMA-ES) size each stage's share of the run's one progress bar.
Plan = list[tuple[str, float, Callable[[], dict[str, Any]]]]


def exact_nodes(problem: Problem) -> frozenset[str]:
    """The generator nodes whose generator has an exact differentiable version."""
    return frozenset(nid for nid in problem.graph.generator_nodes() if problem.graph.nodes[nid].definition.has_torch)


def _set_generator_mode(problem: Problem, mode: GeneratorMode) -> None:
    """Every generator node to `mode`; for "exact", the nodes without an exact version run real."""
    exact = exact_nodes(problem)
    for nid in problem.graph.generator_nodes():
        problem.graph.set_mode(nid, "real" if mode == "exact" and nid not in exact else mode)


def _summary(result, **extra: Any) -> dict[str, Any]:
    return {"best_loss": result.best_loss, "initial_loss": result.initial_loss, "steps": result.steps_run,
            "seconds": result.seconds, "stopped": result.stopped, "history": result.history, **extra}


def _write_back(problem: Problem, theta: GraphParameters, which: str) -> None:
    """Store the optimised group(s) in the graph; untouched parameters keep their exact values."""
    moved = {(r.node, r.name) for r in (theta.refs_f if which == "f" else theta.refs_f + theta.refs_g)}
    for node, values in theta.to_raw().items():
        problem.graph.set_params(node, {k: v for k, v in values.items() if (node, k) in moved})


def _adam_stage(problem: Problem, run: RunDir, stage: str, mode: GeneratorMode, which: Literal["f", "gf"],
                loss: Literal["style", "global"], steps: int, lr: float, halve: int | None, progress: RunProgress,
                lr_g: float | None = None) -> dict[str, Any]:
    """One Adam stage: `which` is "f" (θ_f only) or "gf" (θ_g and θ_f, θ_g at `lr_g` if given);
    writes θ back to the graph."""
    _set_generator_mode(problem, mode)
    theta = problem.evaluator.parameters()
    theta.project_()
    pairs = ([(theta.theta_g, lr if lr_g is None else lr_g)] if which == "gf" else []) + [(theta.theta_f, lr)]
    pairs = [(t, r) for t, r in pairs if t.shape[-1] > 0]
    if not pairs or steps <= 0:
        return {"best_loss": math.nan, "initial_loss": math.nan, "steps": 0, "seconds": 0.0,
                "stopped": "nothing to optimise", "history": []}
    fn = problem.style_loss if loss == "style" else problem.global_loss
    rates = lr if lr_g is None else [r for _, r in pairs]
    result = run_stage(stage, [t for t, _ in pairs], lambda: fn(theta), theta.project_, steps, rates, halve,
                       run.checkpoint(stage), problem.preset.checkpoint_every, progress)
    _write_back(problem, theta, which)
    extra = {"skipped": stage == "stage1" and not result.best_loss < result.initial_loss,
             "nan_steps": result.skipped}
    return _summary(result, **extra)


def _search(problem: Problem, seed: int, progress: RunProgress, mode: Literal["proxy", "real"]) -> dict[str, Any]:
    """Stage II's init search, its samples scored through the proxies or the real generators under
    every placement of the preset; the best θ_g and placement are written to the graph."""
    p = problem.preset
    _set_generator_mode(problem, mode)
    theta = problem.evaluator.parameters()
    theta.project_()
    if theta.theta_g.shape[-1] == 0:
        return {"stopped": "no generator parameters", "history": [], "seconds": 0.0}
    t0 = time.perf_counter()
    found = init_search(problem, theta, p.init_samples, p.init_batch, seed, progress,
                        placement_candidates(p.placement_repeats))
    theta.replace(theta_g=found.theta_g).write_to(problem.graph)
    for nid in problem.graph.generator_nodes():
        problem.graph.set_placement(nid, found.placement)
    first = next(iter(found.scores.values()))
    return {"best_loss": found.best_loss, "initial_loss": first[0], "samples": len(first) - 1,
            "placement": found.placement.to_json(), "placements": len(found.scores),
            "seconds": time.perf_counter() - t0, "history": []}


def _search_units(problem: Problem) -> int:
    p = problem.preset
    return (p.init_samples + 1) * max(1, len(placement_candidates(p.placement_repeats)))


def _polish(problem: Problem, run: RunDir, progress: RunProgress,
            no_grid: frozenset[str] = frozenset()) -> tuple[str, float, Callable[[], dict[str, Any]]]:
    """The real-generator coordinate descent from the current graph and Stage I's state, the lowest kept;
    the continuous parameters of the nodes in `no_grid` are left to Stage III's gradients."""
    p = problem.preset
    on = p.polish_radius != 0 and p.polish_sweeps > 0

    def polish() -> dict[str, Any]:
        if not on:
            return {"stopped": "off in this preset", "history": [], "seconds": 0.0}
        starts = [problem.graph.copy()] + ([run.stage_graph("stage1")] if p.polish_restart else [])
        return _best_of(problem, [(start, functools.partial(
            _coordinate_descent, problem, radius=p.polish_radius, floats=p.polish_floats, sweeps=p.polish_sweeps,
            joint_limit=joint, progress=progress, res=p.polish_res, no_grid=no_grid))
            for start in starts for joint in p.polish_joint])

    units = (1 + p.polish_restart) * sum(_scan_renders(problem, p.polish_radius, p.polish_floats, p.polish_sweeps,
                                                       joint, no_grid) for joint in p.polish_joint) if on else 0
    return ("polish", units, polish)


def _stage1(problem: Problem, run: RunDir, progress: RunProgress) -> tuple[str, float, Callable]:
    p = problem.preset
    return ("stage1", p.stage1_steps + 1, lambda: _adam_stage(problem, run, "stage1", "real", "f", "style",
                                                              p.stage1_steps, p.lr_filters, None, progress))


def _stage2(problem: Problem, run: RunDir, progress: RunProgress) -> tuple[str, float, Callable]:
    p = problem.preset
    return ("stage2", p.stage2_steps + 1, lambda: _adam_stage(problem, run, "stage2", "proxy", "gf", "global",
                                                              p.stage2_steps, p.lr_global, p.halve_every, progress))


def _stage3_real(problem: Problem, run: RunDir, progress: RunProgress) -> tuple[str, float, Callable]:
    """The paper's Stage III: the filters alone, the real generators at Stage II's θ_g."""
    p = problem.preset
    return ("stage3", p.stage3_steps + 1, lambda: _adam_stage(problem, run, "stage3", "real", "f", "style",
                                                              p.stage3_steps, p.lr_filters, None, progress))


def _stage3_exact(problem: Problem, run: RunDir, progress: RunProgress) -> tuple[str, float, Callable]:
    """Stage III through the exact generators: the filters and the continuous θ_g together, on the
    preset's `exact_loss` (default Stage II's objective, feature + α·style: the structure a generator
    parameter moves is what the feature term sees). Counts get no gradient and stay as the search
    left them. A graph without any exact generator gets the paper's Stage III, so the hybrid is then
    exactly ours_polish."""
    p = problem.preset
    if not exact_nodes(problem):
        return _stage3_real(problem, run, progress)
    return ("stage3", p.stage3_steps + 1, lambda: _adam_stage(problem, run, "stage3", "exact", "gf", p.exact_loss,
                                                              p.stage3_steps, p.lr_filters, None, progress,
                                                              lr_g=p.lr_exact))


def ours(problem: Problem, run: RunDir, seed: int, progress: RunProgress, **_: Any) -> Plan:
    return [_stage1(problem, run, progress),
            ("init_search", _search_units(problem), lambda: _search(problem, seed, progress, "proxy")),
            _stage2(problem, run, progress),
            _polish(problem, run, progress, no_grid=exact_nodes(problem)),
            _stage3_exact(problem, run, progress)]


def ours_paper(problem: Problem, run: RunDir, seed: int, progress: RunProgress, **_: Any) -> Plan:
    return [_stage1(problem, run, progress),
            ("init_search", _search_units(problem), lambda: _search(problem, seed, progress, "proxy")),
            _stage2(problem, run, progress),
            _stage3_real(problem, run, progress)]


def ours_polish(problem: Problem, run: RunDir, seed: int, progress: RunProgress, **_: Any) -> Plan:
    return [_stage1(problem, run, progress),
            ("init_search", _search_units(problem), lambda: _search(problem, seed, progress, "proxy")),
            _stage2(problem, run, progress),
            _polish(problem, run, progress),
            _stage3_real(problem, run, progress)]


def exact(problem: Problem, run: RunDir, seed: int, progress: RunProgress, **_: Any) -> Plan:
    return [_stage1(problem, run, progress),
            ("init_search", _search_units(problem), lambda: _search(problem, seed, progress, "real")),
            _polish(problem, run, progress, no_grid=exact_nodes(problem)),
            _stage3_exact(problem, run, progress)]


def match(problem: Problem, run: RunDir, seed: int, progress: RunProgress, **_: Any) -> Plan:
    p = problem.preset
    steps = p.stage1_steps + p.stage2_steps + p.stage3_steps
    return [("match", steps + 1, lambda: _adam_stage(problem, run, "match", "real", "f", "style", steps,
                                                     p.lr_filters, None, progress))]


def _objective(problem: Problem, theta: GraphParameters, res: int | None = None) -> np.ndarray:
    """Stage II's loss for a batch of parameter sets (no gradients), one value per row, at `res`
    (None: the preset's resolution and scales)."""
    loss, res = problem.loss_at(res)
    with torch.no_grad():
        t = loss.terms(problem.render(theta, res), reduction="none")
    return problem.global_total(t).cpu().numpy()


CMA_SAVE_SECONDS = 5.0   # the least time between two checkpoints of the CMA-ES state


def cmaes(problem: Problem, run: RunDir, seed: int, progress: RunProgress, time_budget: float | None = None,
          **_: Any) -> Plan:
    """CMA-ES over every parameter with the real generators for `time_budget` seconds in all.

    The strategy, the best point, the history and the seconds spent are saved in the run's state
    every few seconds and on Ctrl-C, so `--resume` continues the same strategy with the budget left.
    """
    budget = float(time_budget or problem.preset.cmaes_seconds)

    def stage() -> dict[str, Any]:
        _set_generator_mode(problem, "real")
        theta = problem.evaluator.parameters()
        theta.project_()
        pg = theta.theta_g.shape[-1]
        saved = run.state.get("cmaes_progress")
        if saved is not None:
            es, best_x, best_f = ResumableCMA.restore(saved["cma"]), np.array(saved["best_x"]), saved["best_f"]
            history, spent = saved["history"], saved["seconds"]
        else:
            x0 = torch.cat([theta.theta_g, theta.theta_f]).detach().cpu().double().numpy()
            es, best_x, best_f, history, spent = ResumableCMA(x0, seed + 1), x0, math.inf, [], 0.0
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
        return {"best_loss": best_f, "initial_loss": history[0]["total"] if history else math.nan,
                "steps": len(history), "seconds": time.perf_counter() - t0, "evaluations": es.evaluations,
                "history": history}

    return [("cmaes", budget, stage)]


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
                        res: int | None = None, no_grid: frozenset[str] = frozenset()) -> dict[str, Any]:
    """Coordinate descent over θ_g with the real generators and the Stage II objective (at `res`), from
    θ's values: counts within `radius` (None: whole artist range; a node's counts jointly up to
    `joint_limit` combinations), `floats` values per continuous parameter (none on the nodes in
    `no_grid`). Writes the best θ_g to the graph."""
    _set_generator_mode(problem, "real")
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
    return {"best_loss": best, "initial_loss": initial, "steps": len(history) - 1,
            "seconds": time.perf_counter() - t0, "sweeps": done, "history": history}


def _best_of(problem: Problem, starts: list[tuple[Graph, Callable[[GraphParameters], dict[str, Any]]]]
             ) -> dict[str, Any]:
    """Run each search from its start graph's parameters and keep the lowest result in the graph.

    Why: a count that Stage II leaves at a harmonic (28 rows of alternating height for 14) is a local
    optimum that one-block moves cannot leave; Stage I's state (generators as the artist set them)
    is a second start that often lies in the right basin, and the joint and one-at-a-time scans
    take different paths from one start (each finds optima the other misses). History is
    best-so-far over the starts; `start_losses` and `best_start` follow the order of `starts`
    (in the polish: each start graph's joint scan, then its one-at-a-time scan).
    """
    best: tuple[float, dict, dict] | None = None
    history: list[dict[str, Any]] = []
    seconds, seen = 0.0, []
    for start, search in starts:
        for nid in problem.graph.order:
            problem.graph.set_params(nid, start.params(nid))
        theta = problem.evaluator.parameters()
        theta.project_()
        out = search(theta)
        floor = best[0] if best else math.inf
        history += [{**h, "step": len(history) + i, "seconds": seconds + h["seconds"], "total": min(h["total"], floor)}
                    for i, h in enumerate(out["history"])]
        seconds += out["seconds"]
        if best is None or out["best_loss"] < best[0]:
            best = (out["best_loss"], {nid: dict(problem.graph.params(nid)) for nid in problem.graph.order},
                    {**out, "best_start": len(seen)})
        seen.append(out["best_loss"])
    _, params, out = best
    for nid, values in params.items():
        problem.graph.set_params(nid, values)
    return {**out, "initial_loss": history[0]["total"], "seconds": seconds, "steps": len(history) - 1,
            "start_losses": seen, "history": history}


def grid(problem: Problem, run: RunDir, seed: int, progress: RunProgress, **_: Any) -> Plan:
    p = problem.preset

    def search() -> dict[str, Any]:
        theta = problem.evaluator.parameters()
        theta.project_()
        return _coordinate_descent(problem, theta, None, p.grid_values, p.grid_sweeps, progress=progress)

    return [_stage1(problem, run, progress),
            ("grid", _scan_renders(problem, None, p.grid_values, p.grid_sweeps, 1), search),
            _stage3_real(problem, run, progress)]


METHODS = {"ours": ours, "ours_paper": ours_paper, "ours_polish": ours_polish, "exact": exact, "match": match,
           "cmaes": cmaes, "grid": grid}
# The methods whose init search and Stage II run through the learned proxies.
PROXY_METHODS = frozenset({"ours", "ours_paper", "ours_polish"})
