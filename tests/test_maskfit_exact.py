"""The `exact` mask-fitting method: the cheap score, the prior screen, the cheap sweep, batched Adam
through the exact PPTBF (at 32²), the whole method under a budget, and its refusals.

The screen and the sweep run on the stand-in stripe masks (microseconds a render); Adam and the
whole method on the real PPTBF at 32² with the stand-in perceptual loss.
"""

import math

import numpy as np
import pytest
import torch

from diffproxy import generators
from diffproxy.errors import ParamError
from diffproxy.maskfit import MaskLoss, fit_mask, mask_target
from diffproxy.maskfit.exact import CheapScore, ExactOptions, adam_starts, cheap_sweep, exact_search, screen_prior
from diffproxy.maskfit.problem import MaskProblem, OutOfTime
from conftest import TICK
from mask_standins import MASK_STRIPES
from proxy_standins import StandInPerceptual

pytestmark = pytest.mark.usefixtures("standin_generators")

PPTBF = generators.get("pptbf")
GOAL = {"threshold": 0.6, "tiling": 4, "zoom": 4.0}
STRIPES_GOAL = {"threshold": 0.4, "count": 3, "horizontal": True}


def _stripes_problem(budget: float = 60.0, res: int = 64) -> MaskProblem:
    m = mask_target(MASK_STRIPES.render(STRIPES_GOAL, res), "stripes")
    return MaskProblem(MASK_STRIPES, m, MaskLoss(StandInPerceptual(), m.mask), budget=budget, progress=False)


def _pptbf_problem(loss_class: type[MaskLoss] = MaskLoss) -> MaskProblem:
    m = mask_target(PPTBF.render(GOAL, 32), "goal")
    return MaskProblem(PPTBF, m, loss_class(StandInPerceptual(), m.mask), budget=60.0, progress=False)


def test_cheap_score_is_the_loss_at_its_resolution_and_renders_each_parameter_set_once(monkeypatch):
    problem = _stripes_problem()
    cheap = CheapScore(problem, 32)
    renders = []
    real_render = problem.render
    monkeypatch.setattr(problem, "render", lambda params, res=None: renders.append(len(params)) or
                        real_render(params, res))
    thetas = np.stack([MASK_STRIPES.space.normalize(STRIPES_GOAL), MASK_STRIPES.space.normalize({"count": 5})])
    scores = cheap(np.concatenate([thetas, thetas[:1]]))
    expected = MaskLoss(StandInPerceptual(), problem.target.at(32))(
        torch.from_numpy(MASK_STRIPES.render_batch([problem.params(t) for t in thetas], 32))[:, None])
    assert cheap.res == 32 and scores.shape == (3,) and scores[0] == scores[2]
    assert np.allclose(scores[:2], expected.double().numpy(), atol=1e-6) and scores[0] < scores[1]
    assert np.array_equal(cheap(thetas), scores[:2]) and renders == [2]
    assert CheapScore(problem, 128).res == 64   # never finer than the working resolution


def test_cheap_score_stops_when_the_budget_is_spent_once_the_fit_has_a_result():
    problem = _stripes_problem(budget=1e-9)
    cheap = CheapScore(problem, 32)
    assert np.isfinite(cheap(problem.start)).all()   # no real result yet: the screen's first batch runs
    problem.evaluate(problem.start, "start")
    with pytest.raises(OutOfTime):
        cheap(problem.sample(1, seed=0))


def test_screen_returns_the_best_draws_and_scores_each_new_leader_for_real():
    problem = _stripes_problem()
    o = ExactOptions(samples=40, batch=8, starts=3)
    cheap = CheapScore(problem, 32)
    top = screen_prior(problem, cheap, seed=0, o=o)
    assert top.shape == (3, len(MASK_STRIPES.space))
    scores = cheap(top)
    assert np.all(np.diff(scores) >= 0)
    everything = np.concatenate([problem.start[None], problem.sample(40, 0)])
    assert scores[0] == cheap(everything).min()
    real = [h for h in problem.history if h.kind == "real"]
    assert real and all(h.phase == "screen" for h in real)
    assert problem.best.params["count"] == STRIPES_GOAL["count"]   # 41 prior draws find the right count


def test_cheap_sweep_moves_a_wrong_count_to_the_target():
    problem = _stripes_problem()
    x = MASK_STRIPES.space.normalize({**STRIPES_GOAL, "count": 5})
    swept = cheap_sweep(problem, CheapScore(problem, 32), x, ExactOptions())
    params = problem.params(swept)
    assert params["count"] == 3 and params["horizontal"] is True
    assert [h.phase for h in problem.history if h.kind == "real"] == ["sweep"]


def test_adam_on_batched_starts_lowers_each_loss_and_holds_discrete_and_stepwise_parameters():
    problem = _pptbf_problem()
    starts = np.stack([PPTBF.space.normalize({**GOAL, "threshold": t}) for t in (0.3, 0.45)])
    before = problem.evaluate(starts, "start")
    best = adam_starts(problem, problem.loss, 32, starts, ExactOptions(steps=4, lr=0.1, real_every=2), "adam")
    steps = [h.loss for h in problem.history if h.kind == "exact"]
    assert len(steps) == 4 and all(math.isfinite(v) for v in steps) and min(steps[1:]) < steps[0]
    assert sum(h.phase == "adam" and h.kind == "real" for h in problem.history) == 4   # 2 starts × 2
    assert np.all(problem.evaluate(best, "after") < before)
    threshold = PPTBF.space.index("threshold")
    assert np.all(best[:, threshold] > starts[:, threshold])
    held = [PPTBF.space.index(n) for n in ("tiling", "zoom", "aspect", "jmin")]
    assert np.array_equal(best[:, held], starts[:, held]) and np.array_equal(best[:, problem.fixed],
                                                                             starts[:, problem.fixed])


class NonFiniteLoss(MaskLoss):
    """A loss that turns every image into NaN, as a diverging render would."""

    def __call__(self, images):
        return super().__call__(images) * float("nan")


def test_non_finite_steps_end_the_phase_early_with_one_notice():
    problem = _pptbf_problem(NonFiniteLoss)
    starts = PPTBF.space.normalize(GOAL)[None]
    best = adam_starts(problem, problem.loss, 32, starts, ExactOptions(steps=8, real_every=5), "adam")
    assert np.array_equal(best, starts) and not [h for h in problem.history if h.kind == "exact"]
    assert problem.notices == ["exact: Adam at 32² (adam) ended early at step 3 of 8: 3 non-finite losses or "
                               "gradients in a row (skipped: 1, 2, 3); its best θ so far goes on"]


class OneNonFiniteLoss(MaskLoss):
    """NaN at its second call only: a passing non-finite step."""

    calls = 0

    def __call__(self, images):
        self.calls += 1
        return super().__call__(images) * (float("nan") if self.calls == 2 else 1.0)


def test_a_passing_non_finite_step_is_skipped_with_one_notice():
    problem = _pptbf_problem(OneNonFiniteLoss)
    starts = PPTBF.space.normalize(GOAL)[None]
    adam_starts(problem, problem.loss, 32, starts, ExactOptions(steps=4, real_every=5), "adam")
    assert len([h for h in problem.history if h.kind == "exact"]) == 3
    assert problem.notices == ["exact: Adam at 32² (adam) skipped step(s) 2 (non-finite loss or gradient)"]


def test_the_whole_method_runs_every_phase_within_the_budget(ticking_clock):
    """On the (exact, cheap) stripes generator: the screen, both Adam phases and the sweep run."""
    stripes = generators.get("stripes")
    m = mask_target(stripes.render({"stripes": 5, "width": 0.3}, 64), "stripes")
    problem = MaskProblem(stripes, m, MaskLoss(StandInPerceptual(), m.mask), budget=2.0, progress=False)
    o = ExactOptions(samples=12, batch=4, starts=2, steps=2, real_every=1)
    try:
        exact_search(problem, seed=0, exact_options=o)
    except OutOfTime:
        pass
    assert problem.now() <= problem.budget + 20 * TICK
    phases = {h.phase for h in problem.history}
    assert {"screen", "adam_coarse", "adam"} <= phases   # the sweep adds a row only when it moves
    start = problem.loss.score(torch.from_numpy(problem.render([problem.params(problem.start)]))[:, None])
    assert problem.best.loss < float(start["loss"][0]) and len(problem.state["starts"]) == 2



def test_exact_needs_a_generator_with_a_torch_version():
    with pytest.raises(ParamError, match="exact torch version"):
        fit_mask(MASK_STRIPES.render({}, 32), method="exact", generator=MASK_STRIPES,
                 perceptual=StandInPerceptual(), progress=False, time_budget=1.0)


def test_an_unknown_clock_is_refused():
    with pytest.raises(ParamError, match="unknown clock 'gpu'"):
        fit_mask(MASK_STRIPES.render({}, 32), method="cmaes", generator=MASK_STRIPES,
                 perceptual=StandInPerceptual(), progress=False, time_budget=1.0, clock="gpu")


def test_fit_mask_runs_exact_with_its_options_and_the_cpu_clock():
    stripes = generators.get("stripes")
    r = fit_mask(stripes.render({"stripes": 5, "width": 0.3}, 64), method="exact", generator=stripes,
                 perceptual=StandInPerceptual(), progress=False, time_budget=2.0, clock="cpu",
                 exact_options=ExactOptions(samples=6, batch=3, starts=2, steps=2, real_every=1))
    assert r.method == "exact" and r.history[0].phase == "screen" and r.stopped in ("converged", "budget")
    assert sum(h.kind == "exact" for h in r.history) % 2 == 0   # 2 Adam steps per phase and round
