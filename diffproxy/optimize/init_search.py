"""Stage II initialisation: the best of K random generator parameter sets, scored through the proxies."""

from __future__ import annotations

import torch

from ..graph import GraphParameters
from ..progress import SILENT, RunProgress
from .problem import Problem


def init_search(problem: Problem, theta: GraphParameters, samples: int, batch: int, seed: int = 0,
                progress: RunProgress = SILENT) -> tuple[torch.Tensor, list[float]]:
    """Draw `samples` θ_g from the artist prior (the proxies' training distribution), render them in
    batches with the current θ_f, and return the θ_g with the lowest grayscale feature loss.

    The graph's own θ_g competes too, so the search can never make the start worse.
    """
    candidates = torch.cat([theta.theta_g.detach()[None], theta.sample_g(samples, seed=seed)])
    scores: list[float] = []
    with torch.no_grad():
        for i in range(0, len(candidates), batch):
            chunk = candidates[i:i + batch]
            trial = theta.replace(theta_g=chunk, theta_f=theta.theta_f.detach().expand(len(chunk), -1))
            scores += problem.loss.gray_feature(problem.render(trial)).tolist()
            progress.update(len(chunk))
    best = min(range(len(scores)), key=scores.__getitem__)
    return candidates[best].clone(), scores
