"""The optimiser's discrete searches over θ_g with the real generators: the polish's and `grid`'s
coordinate descents and the hybrid's coarse-to-fine ones (the loop itself is
`search.coordinate_descent`), their candidates and share of the progress bar, and the best of
several starts."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Mapping

import numpy as np
import torch

from ..graph import Graph, GraphParameters
from ..progress import SILENT, RunProgress
from ..search import HistoryRecord, coordinate_descent, joint_blocks, spec_values
from .problem import Problem
from .summary import StageSummary


def scan_blocks(theta: GraphParameters, radius: int | None, floats: int, joint_limit: int,
                node_floats: Mapping[str, int] | None = None
                ) -> tuple[list[list[int]], Callable[[int, float], np.ndarray]]:
    """The blocks of θ_g a coordinate descent scans from θ's values, and each column's candidates
    (`floats` values per continuous parameter, `node_floats[node]` on the nodes it names; 0: none).

    Why per node: the hybrid grids an exact node's continuous parameters coarsely (Stage III's
    exact gradients refine them) and a node without an exact generator on the full grid."""
    specs = [r.spec for r in theta.refs_g]
    grids = [(node_floats or {}).get(r.node, floats) for r in theta.refs_g]

    def candidates(j: int, value: float) -> np.ndarray:
        return spec_values(specs[j], value, radius, grids[j])

    x0 = theta.theta_g.detach().cpu().double().numpy()
    sizes = [len(candidates(j, v)) for j, v in enumerate(x0)]
    return joint_blocks(specs, [r.node for r in theta.refs_g], sizes, joint_limit), candidates


def scan_renders(problem: Problem, radius: int | None, floats: int, sweeps: int, joint_limit: int,
                 node_floats: Mapping[str, int] | None = None) -> int:
    """The renders a coordinate descent from the graph's current θ_g scores if it runs every sweep: its
    share of the progress bar (exact for whole-range scans; with a `radius`, counted at the current
    values)."""
    theta = problem.evaluator.parameters()
    blocks, candidates = scan_blocks(theta, radius, floats, joint_limit, node_floats)
    x0 = theta.theta_g.detach().cpu().double().numpy()
    return 1 + sweeps * sum(math.prod(len(candidates(j, float(x0[j]))) for j in b) for b in blocks)


Memo = dict[bytes, float]   # a scoring (resolution, supersampled), θ_f and θ_g (their bytes as rendered) → loss


@dataclasses.dataclass(frozen=True)
class CoarseFirst:
    """A scan block with more than twice `confirm` candidates left to score ranks them at `res`
    (drawn at the scan's resolution and area-averaged, `Problem.render_scored_at`) and scores only
    its best `confirm` at the scan's resolution; the others cannot be chosen. Why: a joint count
    scan scores hundreds of combinations for one move, while the coarse loss of the image the scan
    would score costs a fraction of its own; below twice `confirm`, re-scoring would cost as much
    as it saves (docs/RESULTS.md)."""

    res: int
    confirm: int


def coordinate_scan(problem: Problem, theta: GraphParameters, radius: int | None, floats: int, sweeps: int,
                    joint_limit: int = 1, progress: RunProgress = SILENT, res: int | None = None,
                    node_floats: Mapping[str, int] | None = None, supersample: bool = False,
                    memo: Memo | None = None, coarse: CoarseFirst | None = None) -> StageSummary:
    """Coordinate descent over θ_g with the real generators and the Stage II objective (at `res`,
    `supersample`d or not: `Problem.render_scored_at`), from θ's values: counts within `radius`
    (None: whole artist range; a node's counts jointly up to `joint_limit` combinations), `floats`
    values per continuous parameter (`node_floats[node]` on the nodes it names), large blocks
    ranked `coarse`ly first. Writes the best θ_g to the graph.

    A θ already in `memo` (scored the same way: the scans of one polish) is not rendered again. Why:
    every block's candidates include the current point, a sweep after the last move repeats the
    blocks the previous sweep scored at the same point, and scans from one start share their first
    candidates."""
    problem.set_generator_mode("real")
    like = theta.theta_g.detach()
    blocks, candidates = scan_blocks(theta, radius, floats, joint_limit, node_floats)
    memo = {} if memo is None else memo
    filters = theta.theta_f.detach().cpu().numpy().tobytes()

    def fill(rows: torch.Tensor, keys: list[bytes], at: int | None, drawn_finer: bool,
             drawn_at: int | None = None) -> None:
        """Score into `memo` the rows whose keys it lacks, in batches."""
        fresh = {k: i for i, k in enumerate(keys) if k not in memo}
        t = rows[list(fresh.values())].to(like.device)
        b = problem.preset.init_batch
        for i in range(0, len(t), b):
            losses = problem.objective(theta.replace(theta_g=t[i:i + b]), at, drawn_finer, drawn_at)
            memo.update(zip(list(fresh)[i:i + b], losses.tolist()))

    def score(trial: np.ndarray) -> np.ndarray:
        rows = torch.tensor(trial, dtype=like.dtype)           # the values rendered, and their keys
        points = [filters + row.tobytes() for row in rows.numpy()]
        keys = [f"{res}/{supersample}:".encode() + k for k in points]
        if coarse is not None and sum(k not in memo for k in keys) > 2 * coarse.confirm:
            drawn = problem.loss_at(res)[1]
            ranked = [f"{coarse.res}/True@{drawn}:".encode() + k for k in points]
            fill(rows, ranked, coarse.res, True, drawn)
            best = np.argsort([memo[k] for k in ranked], kind="stable")[:coarse.confirm].tolist()
            fill(rows[best], [keys[i] for i in best], res, supersample)
        else:
            fill(rows, keys, res, supersample)
        progress.update(len(trial))
        return np.array([memo.get(k, math.inf) for k in keys])

    x0 = like.cpu().double().numpy()
    t0 = time.perf_counter()
    initial = float(score(x0[None])[0])
    history = [HistoryRecord(0, 0.0, initial, initial)]

    def log(best: float) -> None:   # a scan's records are its best so far
        history.append(HistoryRecord(len(history), time.perf_counter() - t0, best, best))
        progress.update(0, best=best)

    x, best, done = coordinate_descent(x0, blocks, candidates, score, initial, sweeps, log)
    theta.replace(theta_g=torch.tensor(x, dtype=like.dtype, device=like.device)).write_to(problem.graph)
    return StageSummary(best_loss=best, initial_loss=initial, steps=len(history) - 1,
                        seconds=time.perf_counter() - t0, sweeps=done, history=history)


def best_of_starts(problem: Problem, starts: list[tuple[Graph, Callable[[GraphParameters], StageSummary]]]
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
    history: list[HistoryRecord] = []
    seconds, seen = 0.0, []
    for start, search in starts:
        problem.graph.set_params_from(start)
        theta = problem.evaluator.parameters()
        theta.project_()
        out = search(theta)
        floor = best[0].best_loss if best else math.inf
        history += [dataclasses.replace(h, step=len(history) + i, seconds=seconds + h.seconds,
                                        loss=min(h.loss, floor), best=min(h.loss, floor))
                    for i, h in enumerate(out.history)]
        seconds += out.seconds
        if best is None or out.best_loss < best[0].best_loss:
            best = (dataclasses.replace(out, best_start=len(seen)),
                    {nid: dict(problem.graph.params(nid)) for nid in problem.graph.order})
        seen.append(out.best_loss)
    out, params = best
    for nid, values in params.items():
        problem.graph.set_params(nid, values)
    return dataclasses.replace(out, initial_loss=history[0].loss, seconds=seconds, steps=len(history) - 1,
                               start_losses=seen, history=history)


def keep_lowest(problem: Problem, graphs: list[Graph]) -> None:
    """Set the graph's parameters to those of the one in `graphs` with the lowest Stage II
    objective at the preset's resolution (real generators). Why: the hybrid polish's wide scans rank
    at a coarse resolution, and its local scan must not start above where the polish began."""
    problem.set_generator_mode("real")
    losses = []
    for g in graphs:
        problem.graph.set_params_from(g)
        losses.append(float(problem.objective(problem.evaluator.parameters())[0]))
    best = graphs[int(np.argmin(losses))]
    problem.graph.set_params_from(best)
