"""Stage II initialisation: the best of K random generator parameter sets (`search.score_samples`),
scored through the proxies or the real generators, under each candidate placement of the patterns
(a quarter turn, a repeat)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import torch

from ..graph import GraphParameters, Placement
from ..progress import SILENT, RunProgress
from ..search import SampleScores, score_samples
from .problem import Problem


@dataclass(frozen=True)
class InitResult:
    """The winning θ_g and placement, and every score (graph's own θ_g first, per placement);
    `confirmed`: the rows re-scored at the preset's resolution and their losses there, per placement."""

    theta_g: torch.Tensor
    placement: Placement
    scores: dict[Placement, list[float]]
    confirmed: dict[Placement, dict[int, float]] = field(default_factory=dict)

    @property
    def initial_loss(self) -> float:
        """The start's loss (the graph's own θ_g and placement), on the scale of `best_loss`."""
        start = next(iter(self.scores))
        return self.confirmed[start][0] if self.confirmed else self.scores[start][0]

    @property
    def best_loss(self) -> float:
        """The winner's loss: at the preset's resolution where the search confirmed, else as scored."""
        if self.confirmed:
            return min(min(s.values()) for s in self.confirmed.values())
        return min(min(s) for s in self.scores.values())


def init_search(problem: Problem, theta: GraphParameters, samples: int, batch: int, seed: int = 0,
                progress: RunProgress = SILENT, placements: Sequence[Placement] = (Placement(),),
                res: int | None = None, supersample: bool = False, confirm: int = 0) -> InitResult:
    """Draw `samples` θ_g from the artist prior (the proxies' training distribution), render them in
    batches with the current θ_f under every placement in `placements` (applied to every generator
    node alike: the photo shows the whole material turned or at another scale), and return the
    θ_g and placement with the lowest grayscale feature loss, scored at `res` (None: the preset's;
    `supersample`: rendered at the preset's; see `Problem.render_scored_at`).

    With `confirm` and a `res` below the preset's, each placement's best `confirm` samples are
    scored again at the preset's resolution (and the start with them) and the lowest there wins. Why: no later stage changes
    a placement, and the coarse ranking between placements can be wrong (on red_brick, scored at
    32², it chose the pattern at half size; docs/RESULTS.md), while a few full-resolution renders
    cost little next to the search.

    The graph's own θ_g and placement compete too, so the search can never make the start worse.
    The graph is left with its original placement; the caller applies the winner.
    """
    nodes = problem.graph.generator_nodes()
    original = {nid: problem.graph.placement(nid) for nid in nodes}
    start = original[nodes[0]] if nodes else Placement()
    tried = list(dict.fromkeys([start, *placements]))
    candidates = torch.cat([theta.theta_g.detach()[None], theta.sample_g(samples, seed=seed)])

    def scored(placement: Placement, rows: Sequence[int], at: int | None) -> SampleScores:
        """The gray feature loss at `at` of the candidates `rows` under `placement`."""
        loss, _ = problem.loss_at(at)
        for nid in nodes:
            problem.graph.set_placement(nid, original[nid] if placement == start else placement)

        def score(chunk: torch.Tensor) -> list[float]:
            trial = theta.replace(theta_g=chunk, theta_f=theta.theta_f.detach().expand(len(chunk), -1))
            return loss.gray_feature(problem.render_scored_at(trial, at, supersample)).tolist()
        return score_samples(candidates[list(rows)], score, batch,
                             after_batch=lambda _, losses: progress.update(len(losses)))

    everyone = range(len(candidates))
    confirmed: dict[Placement, dict[int, float]] = {}
    try:
        with torch.no_grad():
            scores = {placement: scored(placement, everyone, res) for placement in tried}
            if confirm > 0 and problem.loss_at(res)[1] < problem.preset.res:
                for placement, row_scores in scores.items():
                    best = row_scores.top(confirm).tolist()
                    if placement == start and 0 not in best:
                        best.append(0)        # the start itself, so the search cannot make it worse there
                    confirmed[placement] = dict(zip(best, scored(placement, best, None).losses.tolist()))
    finally:
        for nid in nodes:
            problem.graph.set_placement(nid, original[nid])
    losses = {p: s.losses.tolist() for p, s in scores.items()}
    final = confirmed or {p: dict(enumerate(s)) for p, s in losses.items()}
    placement, row = min(((p, min(s, key=s.__getitem__)) for p, s in final.items()),
                         key=lambda pr: final[pr[0]][pr[1]])
    return InitResult(candidates[row].clone(), placement, losses, confirmed)
