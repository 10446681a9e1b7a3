"""The optimisation methods, each a sequence of stages over one `Problem`.

`ours`: the paper's three stages (Stage I filters → init search + Stage II through the proxies →
Stage III real generators), with one step of ours between II and III: the *integer polish*, a
coordinate descent over the discrete generator parameters (their whole artist range, or within
±`polish_radius`) from Stage II's rounded result, scored with the real generators. Why: Adam cannot
cross from one integer's basin to another's, so a count Stage II leaves wrong stays wrong through
Stage III, while the real generator tells the few dozen values of a count apart at the cost of a few
dozen renders (benchmarks/recovery.py measures both, `ours` and `ours_paper`).

`match`: filters only (MATch). `cmaes`: gradient-free CMA-ES over every parameter with the real
generators. `grid`: proxy-free coordinate-descent grid search over the generator parameters
between two filter stages (Li et al. 2023).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
import torch
from tqdm import tqdm

from ..graph import GraphParameters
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
        theta = problem.evaluator.parameters()
        theta.project_()
        if p.polish_radius == 0 or not p.polish_sweeps:
            return {"stopped": "off in this preset", "history": [], "seconds": 0.0}
        return _coordinate_descent(problem, theta, _discrete_neighbours(p.polish_radius), p.polish_sweeps)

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


def _objective(problem: Problem, theta: GraphParameters) -> np.ndarray:
    """Stage II's loss for a batch of parameter sets (no gradients), one value per row."""
    with torch.no_grad():
        t = problem.loss.terms(problem.render(theta), reduction="none")
    return (t["feature"] + problem.preset.style_weight * t["style"]).cpu().numpy()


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


def _coordinate_descent(problem: Problem, theta: GraphParameters, values: Callable[[int, Any, float], np.ndarray],
                        sweeps: int) -> dict[str, Any]:
    """Sweep θ_g one parameter at a time over `values(j, spec, x_j)` (normalised) with the real generators.

    Each sweep keeps, per parameter, the value with the lowest Stage II objective; the search ends
    early once a sweep changes nothing, and writes the best θ_g to the graph.
    """
    _set_generator_mode(problem, "real")
    x = theta.theta_g.detach().clone()
    t0 = time.perf_counter()
    best_f = float(_objective(problem, theta.replace(theta_g=x[None]))[0])
    history = [{"step": 0, "seconds": 0.0, "total": best_f}]
    initial, done = best_f, 0
    while done < sweeps:
        done, moved = done + 1, False
        for j, ref in enumerate(theta.refs_g):
            grid_vals = values(j, ref.spec, float(x[j]))
            if not len(grid_vals):
                continue
            cand = x[None].repeat(len(grid_vals), 1)
            cand[:, j] = torch.tensor(grid_vals, dtype=x.dtype)
            fs = np.concatenate([_objective(problem, theta.replace(theta_g=cand[i:i + problem.preset.init_batch]))
                                 for i in range(0, len(cand), problem.preset.init_batch)])
            if fs.min() < best_f:
                best_f, x, moved = float(fs.min()), cand[int(fs.argmin())].clone(), True
            history.append({"step": len(history), "seconds": time.perf_counter() - t0, "total": best_f})
        if not moved:
            break
    theta.replace(theta_g=x).write_to(problem.graph)
    return {"best_loss": best_f, "initial_loss": initial, "steps": len(history) - 1,
            "seconds": time.perf_counter() - t0, "sweeps": done, "history": history}


def _discrete_neighbours(radius: int | None) -> Callable[[int, Any, float], np.ndarray]:
    """Values within `radius` of the current one (None: all), for integer, choice and bool parameters."""
    def values(_j: int, s: Any, x: float) -> np.ndarray:
        if s.kind == "float" or s.is_fixed:
            return np.empty(0)
        if radius is None:
            return s.integer_grid()
        now = round(s.artist_low + x * s.span)
        return s.integer_grid(now - radius, now + radius)
    return values


def grid(problem: Problem, run: RunDir, seed: int, progress: bool, **_: Any) -> list[tuple[str, Callable]]:
    p = problem.preset

    def values(_j: int, s: Any, _x: float) -> np.ndarray:
        if s.kind == "int":
            return s.integer_grid()
        return np.linspace(0.0, 1.0, p.grid_values)

    def search() -> dict[str, Any]:
        theta = problem.evaluator.parameters()
        theta.project_()
        return _coordinate_descent(problem, theta, values, p.grid_sweeps)

    return [
        ("stage1", lambda: _adam_stage(problem, run, "stage1", "real", "f", "style", p.stage1_steps,
                                       p.lr_filters, None, progress)),
        ("grid", search),
        ("stage3", lambda: _adam_stage(problem, run, "stage3", "real", "f", "style", p.stage3_steps,
                                       p.lr_filters, None, progress)),
    ]


METHODS = {"ours": ours, "match": match, "cmaes": cmaes, "grid": grid}
