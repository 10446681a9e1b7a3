"""Stage II initialisation: the best of K random generator parameter sets (`search.score_samples`),
scored through the proxies or the real generators, under each candidate placement of the patterns
(a quarter turn, a repeat); the leading placements then confirmed by a count scan under each."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Sequence, get_args

import torch

from ..errors import CheckpointError
from ..graph import GraphParameters, Placement
from ..progress import SILENT, RunProgress
from ..search import SampleScores, score_samples
from .problem import Problem
from .summary import StageSummary


@dataclass(frozen=True)
class InitResult:
    """Every θ_g row scored (`candidates`, the graph's own first) and every score, per placement;
    `confirmed`: the rows re-scored at the preset's resolution and their losses there, per placement.
    The winner is the lowest row: among the confirmed ones where the search confirmed."""

    candidates: torch.Tensor
    scores: dict[Placement, list[float]]
    confirmed: dict[Placement, dict[int, float]] = field(default_factory=dict)

    def leaders(self, count: int) -> list[tuple[Placement, torch.Tensor, float]]:
        """The `count` placements whose best row scored lowest, lowest first (equals in the order
        tried): each with that row's θ_g and loss."""
        final = self.confirmed or {p: dict(enumerate(s)) for p, s in self.scores.items()}
        best = sorted(((min(rows.values()), i, p, min(rows, key=rows.__getitem__))
                       for i, (p, rows) in enumerate(final.items())), key=lambda t: t[:2])
        return [(p, self.candidates[row].clone(), loss) for loss, _, p, row in best[:count]]

    @property
    def placement(self) -> Placement:
        return self.leaders(1)[0][0]

    @property
    def theta_g(self) -> torch.Tensor:
        return self.leaders(1)[0][1]

    @property
    def initial_loss(self) -> float:
        """The start's loss (the graph's own θ_g and placement), on the scale of `best_loss`."""
        start = next(iter(self.scores))
        return self.confirmed[start][0] if self.confirmed else self.scores[start][0]

    @property
    def best_loss(self) -> float:
        """The winner's loss: at the preset's resolution where the search confirmed, else as scored."""
        return self.leaders(1)[0][2]


def placements_tried(problem: Problem, placements: Sequence[Placement]) -> tuple[Placement, list[Placement]]:
    """The graph's own placement (its first generator's) and every placement the search scores, it first."""
    nodes = problem.graph.generator_nodes()
    start = problem.graph.placement(nodes[0]) if nodes else Placement()
    return start, list(dict.fromkeys([start, *placements]))


def _confirmed_per_placement(problem: Problem, samples: int, res: int | None, confirm: int) -> int:
    """How many rows besides the start each placement re-scores at the preset's resolution: `confirm`
    (at most the prior's samples) where `res` is coarser than the preset's, else none."""
    return min(confirm, samples) if problem.loss_at(res)[1] < problem.preset.res else 0


def search_renders(problem: Problem, samples: int, placements: Sequence[Placement], res: int | None,
                   confirm: int) -> int:
    """The renders `init_search` scores with these arguments: its share of the progress bar."""
    tried = len(placements_tried(problem, placements)[1])
    c = _confirmed_per_placement(problem, samples, res, confirm)
    return (samples + 1 + c) * tried + (c > 0)


def init_search(problem: Problem, theta: GraphParameters, samples: int, batch: int, seed: int = 0,
                progress: RunProgress = SILENT, placements: Sequence[Placement] = (Placement(),),
                res: int | None = None, supersample: bool = False, confirm: int = 0) -> InitResult:
    """Draw `samples` θ_g from the artist prior (the proxies' training distribution), render them in
    batches with the current θ_f under every placement in `placements` (applied to every generator
    node alike: the photo shows the whole material turned or at another scale), and return the
    θ_g and placement with the lowest grayscale feature loss, scored at `res` (None: the preset's;
    `supersample`: rendered at the preset's; see `Problem.render_scored_at`).

    With `confirm` and a `res` below the preset's, each placement's best `confirm` samples are
    scored again at the preset's resolution (under the graph's own placement: the start and the best
    `confirm` others) and the lowest there wins. Why: no later stage changes
    a placement, and the coarse ranking between placements can be wrong (on red_brick, scored at
    32², it chose the pattern at half size; docs/RESULTS.md), while a few full-resolution renders
    cost little next to the search.

    The graph's own θ_g and placement compete too, so the search can never make the start worse.
    The graph is left with its original placement; the caller applies the winner.
    """
    nodes = problem.graph.generator_nodes()
    original = {nid: problem.graph.placement(nid) for nid in nodes}
    start, tried = placements_tried(problem, placements)
    confirm = _confirmed_per_placement(problem, samples, res, confirm)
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
            if confirm > 0:
                for placement, row_scores in scores.items():
                    best = row_scores.top(confirm + (placement == start)).tolist()
                    if placement == start:    # the start itself, so the search cannot make it worse there
                        best = [0] + [r for r in best if r != 0][:confirm]
                    confirmed[placement] = dict(zip(best, scored(placement, best, None).losses.tolist()))
    finally:
        for nid in nodes:
            problem.graph.set_placement(nid, original[nid])
    return InitResult(candidates, {p: s.losses.tolist() for p, s in scores.items()}, confirmed)


@dataclass(frozen=True)
class ScannedPlacement:
    """One leading placement after its count scan (`rescan_placements`): a digest of the θ_g the scan
    started from (a saved result is reused only for the same placement and start), every node's
    parameters as the scan left them, the scan's own loss (at its resolution) and the Stage II
    objective of that result at the preset's resolution (`full_loss`, what decides between them)."""

    placement: Placement
    start: str
    params: dict[str, dict[str, Any]]
    loss: float
    full_loss: float
    sample: dict[str, dict[str, Any]]       # every node's parameters before the scan: its best sample's

    def to_json(self) -> dict[str, Any]:
        return {**self.placement.to_json(), "start": self.start, "loss": self.loss, "full_loss": self.full_loss,
                "params": self.params, "sample": self.sample}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> ScannedPlacement:
        """A saved rescan result (run.json); an unusable one (edited, or written by an older version)
        is a `CheckpointError` naming what is missing."""
        try:
            return cls(Placement.from_json({k: doc[k] for k in ("rotate", "repeat")}, "a saved placement rescan"),
                       str(doc["start"]), dict(doc["params"]), float(doc["loss"]), float(doc["full_loss"]),
                       dict(doc["sample"]))
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"run.json holds an unusable placement rescan result ({e!r} in {doc}); "
                                  f"use --force to start over") from None

    def start_params(self, start: StartKind) -> dict[str, dict[str, Any]]:
        """The parameters a run continues from under this placement: the scan's result or its sample."""
        return self.params if start == "scanned" else self.sample


# Where a carried placement's later stages start: its scanned result or the best prior sample under it.
StartKind = Literal["scanned", "sample"]


def near_ties(results: Sequence[ScannedPlacement], margin: float) -> list[tuple[ScannedPlacement, StartKind]]:
    """The starts a run finishes (Stage II and the polish) beside the kept placement's scanned
    result: every rescanned placement whose full-resolution loss is within `margin` (relative) of
    the lowest, from its scanned result and from its sample (0: none).

    Why both starts and a margin: on paving_stones (docs/RESULTS.md) three placements that draw the
    same tiling lay within 0.4 % of each other after their scans, the lowest there ended 5.7× higher
    in feature loss than the third of them, and that one won only from its sample (from its scanned
    result it ended 4.8× higher); the polish's result told them apart by 18 %, nothing before it did.
    On ceramic_tiles the 64² score preferred a repeat of 2 over the target's placement by 0.4 %.
    """
    if margin <= 0 or not results:
        return []
    kept = min(results, key=lambda r: r.full_loss)
    near = [r for r in results if r.full_loss <= kept.full_loss * (1 + margin)]
    return [(r, s) for r in near for s in get_args(StartKind) if (r, s) != (kept, "scanned")]


def start_digest(theta_g: torch.Tensor) -> str:
    """The first 16 hex digits of the SHA-256 of θ_g's bytes: which start a saved scan ran from."""
    return hashlib.sha256(theta_g.detach().cpu().contiguous().numpy().tobytes()).hexdigest()[:16]


def rescan_placements(problem: Problem, theta: GraphParameters,
                      leaders: Sequence[tuple[Placement, torch.Tensor, float]],
                      scan: Callable[[], StageSummary], saved: Sequence[ScannedPlacement] = (),
                      save: Callable[[ScannedPlacement], None] = lambda _: None,
                      reused: Callable[[], None] = lambda: None) -> list[ScannedPlacement]:
    """Under each leading placement (`InitResult.leaders`), from its best θ_g, run `scan` (a count
    search from the graph's parameters that leaves its best in the graph), score its result once at
    the preset's resolution, and leave the graph at the lowest there: its placement on every
    generator node and its parameters. Returns every placement's result, in the leaders' order.

    A result in `saved` for the same placement and start is taken as it is instead of scanning
    again (`reused` is told), and each new one is handed to `save` as soon as it is made: a run
    interrupted in the rescan resumes after the placements it finished.

    Why the rescan: the sample search ranks placements by their best prior sample, before any count
    is searched, and no later stage changes a placement; on ceramic_tiles and cobblestone_arcs the
    best of 101 samples under a repeat of 2 beat the best under the target's own placement, while a
    count scan takes each placement's pattern to its own best counts (docs/RESULTS.md). Why the
    full-resolution score decides: the scans rank at a coarse resolution (cobblestone_arcs' own
    placement led by 0.75 % at 32² and by 8 % at 64²); where that is a near tie too, the method's
    later stages decide (`near_ties`).
    """
    nodes = problem.graph.generator_nodes()
    earlier = {(s.placement, s.start): s for s in saved}
    results: list[ScannedPlacement] = []
    for placement, theta_g, _ in leaders:
        for nid in nodes:
            problem.graph.set_placement(nid, placement)
        theta.replace(theta_g=theta_g).write_to(problem.graph)
        start = start_digest(theta_g)
        result = earlier.get((placement, start))
        if result is not None:
            reused()
        else:
            sample = all_params(problem)
            loss = scan().best_loss
            problem.set_generator_mode("real")
            full = float(problem.objective(problem.evaluator.parameters())[0])
            result = ScannedPlacement(placement, start, all_params(problem), loss, full, sample)
            save(result)
        results.append(result)
    problem.set_generator_mode("real")      # as a scan leaves it, where every result was reused too
    kept = min(results, key=lambda r: r.full_loss)      # equals: the first, in the leaders' order
    set_start(problem, kept.placement, kept.params)
    return results


def set_start(problem: Problem, placement: Placement, params: dict[str, dict[str, Any]]) -> None:
    """Put the graph at `params` (every node's) with `placement` on every generator node."""
    for nid, values in params.items():
        problem.graph.set_params(nid, values)
    for nid in problem.graph.generator_nodes():
        problem.graph.set_placement(nid, placement)


def all_params(problem: Problem) -> dict[str, dict[str, Any]]:
    """Every node's parameters, as a saved start or result holds them."""
    return {nid: dict(problem.graph.params(nid)) for nid in problem.graph.order}
