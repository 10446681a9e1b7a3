"""The `exact` mask-fitting method: a cheap prior screen, cheap discrete sweeps, Adam through `render_torch`.

Where the time of the first version went (docs/pptbf.md): one Adam step through the exact PPTBF
(forward and backward of the render and the perceptual loss) costs about four real evaluations
at 64², and its gradient reaches only the contour pixels, so 30 steps bought less than the same
time of Powell's sweeps. A real render scored at a lower resolution ranks candidates nearly as
the 64² loss does (Spearman 0.84–0.98 over 128 prior draws on four held-out targets; the 64² best
was in the 32² top five on all four), and the best of 128 prior draws already beat CMA-ES's 90 s
result on both targets measured. At 32² the loss costs a third of its 64² price, but most of a
PPTBF render is its resolution-independent set-up (the cell polygons), so a 32² score costs
between a half and a third of a real evaluation. So the method screens the artist prior at the
low resolution, confirming each new leader with a real evaluation, then spends Adam steps on the
continuous parameters of the best starts, all of them in one batched `render_torch` call at the
low resolution, sweeps the discrete and stepwise parameters of the best start scored at the low
resolution too, and runs Adam again at the working resolution. Measured: docs/RESULTS.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ..search import MAX_SKIPPED_IN_A_ROW, coordinate_descent, run_adam, score_samples
from ..generators.pptbf import STEPWISE
from .loss import MaskLoss
from .problem import CONVERGED, MaskProblem, OutOfTime


@dataclass(frozen=True)
class ExactOptions:
    """How `exact` spends its time (the run also ends when the budget does)."""

    screen_res: int = 32        # resolution of the cheap scores (the backbone needs at least 32²)
    samples: int = 256          # artist-prior draws screened (plus the start θ)
    batch: int = 4              # draws rendered and scored together (the first real result comes after one batch)
    screen_share: float = 0.35  # the screen stops (after its first batch) at this share of the budget
    starts: int = 4             # best screened θ confirmed for real and refined by Adam together
    stepwise_grid: int = 9      # even grid over each piecewise-constant continuous parameter
    steps: int = 10             # Adam steps per round at each resolution
    lr: float = 0.05            # normalised units
    real_every: int = 5         # Adam steps between real evaluations of every start


class CheapScore:
    """Real renders scored at `res` against the area-averaged target: a ranking at a fraction of the
    cost of a real evaluation. Scores are remembered per rounded parameter set; `OutOfTime` once the
    budget is spent and the fit has a real result, as `MaskProblem.evaluate` does."""

    def __init__(self, problem: MaskProblem, res: int) -> None:
        self.problem, self.res = problem, min(res, problem.target.res)
        loss = problem.loss
        self.loss = loss if self.res == problem.target.res else MaskLoss(
            loss.perceptual, problem.target.at(self.res).to(problem.device), loss.feature_weight, loss.style_weight)
        self._memo: dict[tuple, float] = {}

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        """Cheap losses of normalised θ rows [N, P]."""
        thetas = np.atleast_2d(thetas)
        params = [self.problem.params(t) for t in thetas]
        keys = [tuple(p.values()) for p in params]
        first: dict[tuple, int] = {}   # the first row of each parameter set not scored yet
        for i, k in enumerate(keys):
            if k not in self._memo:
                first.setdefault(k, i)
        todo = list(first.values())
        if todo:
            if self.problem.best is not None and self.problem.out_of_time():
                raise OutOfTime
            images = torch.from_numpy(self.problem.render([params[i] for i in todo], self.res))[:, None]
            with torch.no_grad():
                losses = self.loss(images.to(self.problem.device)).double().cpu().tolist()
            for i, v in zip(todo, losses):
                self._memo[keys[i]] = v
        return np.array([self._memo[k] for k in keys])


def screen_prior(problem: MaskProblem, cheap: CheapScore, seed: int, o: ExactOptions) -> np.ndarray:
    """The `starts` best of the start θ and `samples` prior draws by cheap score, scored for real.

    Each batch's best is scored for real as soon as it leads the screen, so the fit has a real
    result within the first batch and the history shows how quickly the screen gets there.
    """
    candidates = np.concatenate([problem.start[None], problem.sample(o.samples, seed)])
    lead = [np.inf]

    def confirm_leader(first: int, batch: np.ndarray) -> None:
        j = int(np.argmin(batch))
        if batch[j] < lead[0]:
            lead[0] = float(batch[j])
            problem.evaluate(candidates[first + j], "screen")

    screened = score_samples(candidates, cheap, o.batch, lambda: problem.now() >= o.screen_share * problem.budget,
                             confirm_leader)
    top = candidates[screened.top(o.starts)]
    problem.evaluate(top, "screen")
    return top


def cheap_sweep(problem: MaskProblem, cheap: CheapScore, x: np.ndarray, o: ExactOptions) -> np.ndarray:
    """One sweep of every discrete parameter's artist values and an even grid over each stepwise one,
    the others held, scored cheaply; the result is scored for real."""
    grid = np.linspace(0.0, 1.0, o.stepwise_grid)

    def values(i: int, value: float) -> np.ndarray:
        s = problem.space.specs[i]
        if s.kind == "float":
            return grid[np.abs(grid - value) > 1e-9]
        v = s.integer_grid()
        return v[np.rint(v * s.span) != np.rint(value * s.span)]

    stepwise = [i for i in problem.continuous if problem.space.specs[i].name in STEPWISE]
    blocks = [[i] for i in problem.discrete + stepwise]
    x, _, _ = coordinate_descent(x, blocks, values, cheap, float(cheap(x)[0]), sweeps=1)
    problem.evaluate(x, "sweep")
    return x


def _gradient_columns(problem: MaskProblem) -> list[int]:
    """The continuous parameters the image is differentiable in (not the stepwise ones)."""
    return [i for i in problem.continuous if problem.space.specs[i].name not in STEPWISE]


def adam_starts(problem: MaskProblem, loss: MaskLoss, res: int, starts: np.ndarray, o: ExactOptions,
                phase: str) -> np.ndarray:
    """Adam (`search.run_adam`, a best per start) on the continuous θ of every start at once through
    one batched `render_torch` at `res`.

    Discrete and stepwise parameters are held. A step whose loss or gradient is not finite is
    skipped; `search.MAX_SKIPPED_IN_A_ROW` of them in a row end the phase early, and then the
    caller's real evaluation of the returned θ is the phase's last one. Either is one notice per
    phase, naming the skipped steps.
    Every start is scored for real every `real_every` steps and at the end (the problem keeps the
    best); returns each start's θ of lowest differentiable loss.
    """
    free = _gradient_columns(problem)
    if not free:
        return starts
    specs = [problem.space.specs[i] for i in free]
    lows = torch.tensor([s.artist_low for s in specs], dtype=torch.float32)
    spans = torch.tensor([s.span for s in specs], dtype=torch.float32)
    rows, moved = [problem.params(x) for x in starts], {s.name for s in specs}
    held = {name: torch.tensor([r[name] for r in rows]) for name in problem.space.names if name not in moved}
    theta = torch.tensor(starts[:, free], dtype=torch.float32, requires_grad=True)

    def losses() -> dict[str, torch.Tensor]:
        raw = lows + theta * spans
        params = {**held, **{s.name: raw[:, k] for k, s in enumerate(specs)}}
        images = problem.generator.render_torch(params, res, seed=problem.render_seed)
        rows = loss(images[:, None].to(problem.device))
        return {"total": rows.sum(), "rows": rows}

    def with_best(best: list[torch.Tensor]) -> np.ndarray:
        thetas = starts.copy()
        thetas[:, free] = best[0].detach().double().cpu().numpy()
        return thetas

    def check_budget(_step: int) -> None:
        if problem.out_of_time():
            raise OutOfTime

    def after_evaluation(step: int, best: list[torch.Tensor], values: dict[str, torch.Tensor]) -> None:
        problem.log_proxy(phase, float(values["rows"].detach().double().min()), kind="exact")
        if (step + 1) % o.real_every == 0 or step + 1 == o.steps:
            problem.evaluate(with_best(best), phase)

    # run_adam's step k is this method's step k + 1: `o.steps` evaluations, each but the last followed
    # by an update (θ after the last one would never be scored)
    result = run_adam(phase, [theta], losses, lambda: theta.clamp_(0.0, 1.0), o.steps - 1, o.lr, keep_best=True,
                      best_per_row=True, before_step=check_budget, after_evaluation=after_evaluation, kind="exact")
    if result.skipped:
        skipped = ", ".join(str(step + 1) for step in result.skipped)
        problem.notices.append(
            f"exact: Adam at {res}² ({phase}) ended early at step {result.skipped[-1] + 1} of {o.steps}: "
            f"{MAX_SKIPPED_IN_A_ROW} non-finite losses or gradients in a row (skipped: {skipped}); its best θ "
            f"so far goes on" if result.stopped == "nan" else
            f"exact: Adam at {res}² ({phase}) skipped step(s) {skipped} (non-finite loss or gradient)")
    if not np.isfinite(result.best_rows).any():
        return starts
    return with_best([theta])


def exact_search(problem: MaskProblem, *, seed: int = 0, exact_options: ExactOptions = ExactOptions(),
                 **_: Any) -> str:
    """Cheap prior screen, then rounds of Adam on the best starts at the screen resolution, a cheap
    sweep of the best of them, and Adam at the working resolution, until a round stalls or the
    budget ends (`OutOfTime`)."""
    o = exact_options
    cheap = CheapScore(problem, o.screen_res)
    state = problem.state or {}
    starts = np.array(state["starts"]) if "starts" in state else screen_prior(problem, cheap, seed, o)
    problem.checkpoint({"starts": starts.tolist()}, force=True)
    while True:
        before = problem.best.loss
        if cheap.res < problem.target.res:
            starts = adam_starts(problem, cheap.loss, cheap.res, starts, o, "adam_coarse")
        starts = starts[np.argsort(problem.evaluate(starts, "adam_coarse"))]   # scored already, unless Adam ended early
        starts[0] = cheap_sweep(problem, cheap, starts[0], o)
        starts = adam_starts(problem, problem.loss, problem.target.res, starts, o, "adam")
        starts = starts[np.argsort(problem.evaluate(starts, "adam"))]
        problem.checkpoint({"starts": starts.tolist()}, force=True)
        if before - problem.best.loss <= CONVERGED * abs(before):
            return "converged"
