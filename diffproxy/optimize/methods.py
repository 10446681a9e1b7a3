"""The optimisation methods, each a sequence of stages over one `Problem`.

`ours`: the paper's three stages (Stage I filters → init search + Stage II through the proxies →
Stage III real generators), with one step of ours between II and III: the *polish*, a coordinate
descent over the generator parameters scored with the real generators: each node's counts jointly
(their whole artist range, or within ±`polish_radius`) and again one at a time, each continuous one
over a coarse grid, from Stage II's rounded result and from Stage I's state, the best kept. Why:
Adam cannot cross from one integer's basin to another's, so a count Stage II leaves wrong stays
wrong through Stage III, while the real generator tells the few hundred count combinations apart at
the cost of as many renders (benchmarks/recovery.py measures both, `ours` and `ours_paper`).

`match`: filters only (MATch). `cmaes`: gradient-free CMA-ES over every parameter with the real
generators. `grid`: proxy-free coordinate-descent grid search over the generator parameters
between two filter stages (Li et al. 2023).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any, Callable

import numpy as np
import torch
from tqdm import tqdm

from ..coordinate_descent import coordinate_descent, joint_blocks, spec_values
from ..graph import Graph, GraphParameters
from .init_search import init_search
from .problem import Problem
from .rundir import RunDir
from .stage import run_stage


def _set_generator_mode(problem: Problem, mode: str) -> None:
    for nid in problem.graph.generator_nodes():
        problem.graph.set_mode(nid, mode)


def _summary(result, **extra: Any) -> dict[str, Any]:
    return {"best_loss": result.best_loss, "initial_loss": result.initial_loss, "steps": result.steps_run,
            "seconds": result.seconds, "stopped": result.stopped, "history": result.history, **extra}


def _write_back(problem: Problem, theta: GraphParameters, which: str) -> None:
    """Store the optimised group(s) in the graph; untouched parameters keep their exact values."""
    moved = {(r.node, r.name) for r in (theta.refs_f if which == "f" else theta.refs_f + theta.refs_g)}
    for node, values in theta.to_raw().items():
        problem.graph.set_params(node, {k: v for k, v in values.items() if (node, k) in moved})


def _adam_stage(problem: Problem, run: RunDir, stage: str, mode: str, which: str, loss: str, steps: int,
                lr: float, halve: int | None, progress: bool) -> dict[str, Any]:
    """One Adam stage: `which` is "f" (θ_f only) or "gf" (θ_g and θ_f); writes θ back to the graph."""
    _set_generator_mode(problem, mode)
    theta = problem.evaluator.parameters()
    theta.project_()
    leaves = [theta.theta_f] if which == "f" else theta.leaves
    leaves = [t for t in leaves if t.shape[-1] > 0]
    if not leaves or steps <= 0:
        return {"best_loss": math.nan, "initial_loss": math.nan, "steps": 0, "seconds": 0.0,
                "stopped": "nothing to optimise", "history": []}
    fn = problem.style_loss if loss == "style" else problem.global_loss
    result = run_stage(stage, leaves, lambda: fn(theta), theta.project_, steps, lr, halve,
                       run.checkpoint(stage), problem.preset.checkpoint_every, progress)
    _write_back(problem, theta, which)
    extra = {"skipped": stage == "stage1" and not result.best_loss < result.initial_loss}
    return _summary(result, **extra)


def ours(problem: Problem, run: RunDir, seed: int, progress: bool, **_: Any) -> list[tuple[str, Callable]]:
    p = problem.preset

    def search() -> dict[str, Any]:
        _set_generator_mode(problem, "proxy")
        theta = problem.evaluator.parameters()
        theta.project_()
        if theta.theta_g.shape[-1] == 0:
            return {"stopped": "no generator parameters", "history": [], "seconds": 0.0}
        t0 = time.perf_counter()
        best, scores = init_search(problem, theta, p.init_samples, p.init_batch, seed, progress)
        theta.replace(theta_g=best).write_to(problem.graph)
        return {"best_loss": min(scores), "initial_loss": scores[0], "samples": len(scores) - 1,
                "seconds": time.perf_counter() - t0, "history": []}

    def polish() -> dict[str, Any]:
        if p.polish_radius == 0 or not p.polish_sweeps:
            return {"stopped": "off in this preset", "history": [], "seconds": 0.0}
        starts = [problem.graph.copy()] + ([run.stage_graph("stage1")] if p.polish_restart else [])
        return _best_of(problem, [(start, functools.partial(
            _coordinate_descent, problem, radius=p.polish_radius, floats=p.polish_floats, sweeps=p.polish_sweeps,
            joint_limit=joint, progress=progress, res=p.polish_res)) for start in starts for joint in p.polish_joint])

    return [
        ("stage1", lambda: _adam_stage(problem, run, "stage1", "real", "f", "style", p.stage1_steps,
                                       p.lr_filters, None, progress)),
        ("init_search", search),
        ("stage2", lambda: _adam_stage(problem, run, "stage2", "proxy", "gf", "global", p.stage2_steps,
                                       p.lr_global, p.halve_every, progress)),
        ("polish", polish),
        ("stage3", lambda: _adam_stage(problem, run, "stage3", "real", "f", "style", p.stage3_steps,
                                       p.lr_filters, None, progress)),
    ]


def match(problem: Problem, run: RunDir, seed: int, progress: bool, **_: Any) -> list[tuple[str, Callable]]:
    p = problem.preset
    steps = p.stage1_steps + p.stage2_steps + p.stage3_steps
    return [("match", lambda: _adam_stage(problem, run, "match", "real", "f", "style", steps, p.lr_filters,
                                          None, progress))]


def _objective(problem: Problem, theta: GraphParameters, res: int | None = None) -> np.ndarray:
    """Stage II's loss for a batch of parameter sets (no gradients), one value per row, at `res`
    (None: the preset's resolution and scales)."""
    loss, res = problem.loss_at(res)
    with torch.no_grad():
        t = loss.terms(problem.render(theta, res), reduction="none")
    return problem.global_total(t).cpu().numpy()


def cmaes(problem: Problem, run: RunDir, seed: int, progress: bool, time_budget: float | None = None,
          **_: Any) -> list[tuple[str, Callable]]:
    import cma

    budget = float(time_budget or problem.preset.cmaes_seconds)

    def stage() -> dict[str, Any]:
        _set_generator_mode(problem, "real")
        theta = problem.evaluator.parameters()
        theta.project_()
        pg = theta.theta_g.shape[-1]
        x0 = torch.cat([theta.theta_g, theta.theta_f]).detach().cpu().double().numpy()
        es = cma.CMAEvolutionStrategy(x0, 0.25, {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9})
        t0 = time.perf_counter()
        history, best_x, best_f = [], x0, math.inf
        bar = tqdm(desc="cmaes", disable=not progress, leave=False, unit="gen")
        while time.perf_counter() - t0 < budget and not es.stop():
            xs = np.clip(np.array(es.ask()), 0.0, 1.0)
            xt = torch.tensor(xs, dtype=theta.theta_g.dtype, device=theta.theta_g.device)
            fs = _objective(problem, theta.replace(theta_g=xt[:, :pg], theta_f=xt[:, pg:]))
            es.tell(list(xs), fs.tolist())
            if fs.min() < best_f:
                best_f, best_x = float(fs.min()), xs[int(fs.argmin())]
            history.append({"step": len(history), "seconds": time.perf_counter() - t0, "total": best_f})
            bar.update()
            bar.set_postfix(best=f"{best_f:.4f}")
        bar.close()
        xb = torch.tensor(best_x, dtype=theta.theta_g.dtype)
        theta.replace(theta_g=xb[:pg], theta_f=xb[pg:]).write_to(problem.graph)
        return {"best_loss": best_f, "initial_loss": history[0]["total"] if history else math.nan,
                "steps": len(history), "seconds": time.perf_counter() - t0, "evaluations": es.countevals,
                "history": history}

    return [("cmaes", stage)]


def _coordinate_descent(problem: Problem, theta: GraphParameters, radius: int | None, floats: int, sweeps: int,
                        joint_limit: int = 1, progress: bool = False, desc: str = "polish",
                        res: int | None = None) -> dict[str, Any]:
    """Coordinate descent over θ_g with the real generators and the Stage II objective (at `res`), from
    θ's values: counts within `radius` (None: whole artist range; a node's counts jointly up to
    `joint_limit` combinations), `floats` values per continuous parameter. Writes the best θ_g to
    the graph."""
    _set_generator_mode(problem, "real")
    like = theta.theta_g.detach()
    specs = [r.spec for r in theta.refs_g]

    def candidates(j: int, value: float) -> np.ndarray:
        return spec_values(specs[j], value, radius, floats)

    def score(trial: np.ndarray) -> np.ndarray:
        t = torch.tensor(trial, dtype=like.dtype, device=like.device)
        b = problem.preset.init_batch
        return np.concatenate([_objective(problem, theta.replace(theta_g=t[i:i + b]), res) for i in range(0, len(t), b)])

    x0 = like.cpu().double().numpy()
    t0 = time.perf_counter()
    initial = float(score(x0[None])[0])
    history = [{"step": 0, "seconds": 0.0, "total": initial}]

    blocks = joint_blocks(specs, [r.node for r in theta.refs_g], [len(candidates(j, v)) for j, v in enumerate(x0)],
                          joint_limit)
    bar = tqdm(total=sweeps * len(blocks), desc=desc, disable=not progress, leave=False, unit="block")

    def log(best: float) -> None:
        history.append({"step": len(history), "seconds": time.perf_counter() - t0, "total": best})
        bar.update()
        bar.set_postfix(best=f"{best:.4f}")

    x, best, done = coordinate_descent(x0, blocks, candidates, score, initial, sweeps, log)
    bar.close()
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


def grid(problem: Problem, run: RunDir, seed: int, progress: bool, **_: Any) -> list[tuple[str, Callable]]:
    p = problem.preset

    def search() -> dict[str, Any]:
        theta = problem.evaluator.parameters()
        theta.project_()
        return _coordinate_descent(problem, theta, None, p.grid_values, p.grid_sweeps, progress=progress,
                                   desc="grid")

    return [
        ("stage1", lambda: _adam_stage(problem, run, "stage1", "real", "f", "style", p.stage1_steps,
                                       p.lr_filters, None, progress)),
        ("grid", search),
        ("stage3", lambda: _adam_stage(problem, run, "stage3", "real", "f", "style", p.stage3_steps,
                                       p.lr_filters, None, progress)),
    ]


METHODS = {"ours": ours, "match": match, "cmaes": cmaes, "grid": grid}
