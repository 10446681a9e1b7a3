"""Stage II initialisation: the best of K random generator parameter sets (`search.score_samples`),
scored through the proxies or the real generators, under each candidate placement of the patterns
(a quarter turn, a repeat)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from ..graph import GraphParameters, Placement
from ..progress import SILENT, RunProgress
from ..search import SampleScores, score_samples
from .problem import Problem


@dataclass(frozen=True)
class InitResult:
    """The winning θ_g and placement, and every score (graph's own θ_g first, per placement)."""

    theta_g: torch.Tensor
    placement: Placement
    scores: dict[Placement, list[float]]

    @property
    def best_loss(self) -> float:
        return min(min(s) for s in self.scores.values())


def init_search(problem: Problem, theta: GraphParameters, samples: int, batch: int, seed: int = 0,
                progress: RunProgress = SILENT, placements: Sequence[Placement] = (Placement(),),
                res: int | None = None, supersample: bool = False) -> InitResult:
    """Draw `samples` θ_g from the artist prior (the proxies' training distribution), render them in
    batches with the current θ_f under every placement in `placements` (applied to every generator
    node alike: the photo shows the whole material turned or at another scale), and return the
    θ_g and placement with the lowest grayscale feature loss, scored at `res` (None: the preset's;
    `supersample`: rendered at the preset's; see `Problem.render_scored_at`).

    The graph's own θ_g and placement compete too, so the search can never make the start worse.
    The graph is left with its original placement; the caller applies the winner.
    """
    nodes = problem.graph.generator_nodes()
    original = {nid: problem.graph.placement(nid) for nid in nodes}
    start = original[nodes[0]] if nodes else Placement()
    tried = list(dict.fromkeys([start, *placements]))
    candidates = torch.cat([theta.theta_g.detach()[None], theta.sample_g(samples, seed=seed)])
    scored: dict[Placement, SampleScores] = {}
    loss, _ = problem.loss_at(res)

    def score(chunk: torch.Tensor) -> list[float]:
        trial = theta.replace(theta_g=chunk, theta_f=theta.theta_f.detach().expand(len(chunk), -1))
        return loss.gray_feature(problem.render_scored_at(trial, res, supersample)).tolist()

    try:
        with torch.no_grad():
            for placement in tried:
                for nid in nodes:
                    problem.graph.set_placement(nid, original[nid] if placement == start else placement)
                scored[placement] = score_samples(candidates, score, batch,
                                                  after_batch=lambda _, losses: progress.update(len(losses)))
    finally:
        for nid in nodes:
            problem.graph.set_placement(nid, original[nid])
    placement = min(scored, key=lambda p: scored[p].losses[scored[p].best])   # the first of equals
    return InitResult(candidates[scored[placement].best].clone(), placement,
                      {p: s.losses.tolist() for p, s in scored.items()})
