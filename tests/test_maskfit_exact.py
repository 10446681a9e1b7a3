"""The `exact` mask-fitting method: Adam through the exact PPTBF at 32², and its refusals."""

import math

import numpy as np
import pytest

from diffproxy import generators
from diffproxy.errors import ParamError
from diffproxy.maskfit import MaskLoss, fit_mask, mask_target
from diffproxy.maskfit.methods import ExactOptions, exact_adam
from diffproxy.maskfit.problem import MaskProblem
from mask_standins import MASK_STRIPES
from proxy_standins import StandInPerceptual

PPTBF = generators.get("pptbf")
GOAL = {"threshold": 0.6, "tiling": 4, "zoom": 4.0}


def test_adam_through_the_exact_pptbf_lowers_the_loss_and_scores_for_real():
    m = mask_target(PPTBF.render(GOAL, 32), "goal")
    problem = MaskProblem(PPTBF, m, MaskLoss(StandInPerceptual(), m.mask), budget=60.0, progress=False)
    x = PPTBF.space.normalize({**GOAL, "threshold": 0.3})
    fx = float(problem.evaluate(x, "start")[0])
    best_x, best_f = exact_adam(problem, x, fx, ExactOptions(steps=6, lr=0.1, real_every=3))
    steps = [h["loss"] for h in problem.history if h["kind"] == "exact"]
    assert len(steps) == 6 and all(math.isfinite(v) for v in steps) and min(steps[1:]) < steps[0]
    assert sum(h["phase"] == "exact" and h["kind"] == "real" for h in problem.history) == 2
    assert best_f < fx and best_x[PPTBF.space.index("threshold")] > x[PPTBF.space.index("threshold")]
    zoom = PPTBF.space.index("zoom")
    assert best_x[zoom] == x[zoom] and np.array_equal(best_x[problem.fixed], x[problem.fixed])


def test_exact_needs_a_generator_with_a_torch_version():
    with pytest.raises(ParamError, match="exact torch version"):
        fit_mask(MASK_STRIPES.render({}, 32), method="exact", generator=MASK_STRIPES,
                 perceptual=StandInPerceptual(), progress=False, time_budget=1.0)


class NonFiniteLoss(MaskLoss):
    """A loss that turns every image into NaN, as a diverging render would."""

    def __call__(self, images):
        return super().__call__(images) * float("nan")


def test_a_non_finite_step_is_skipped_and_reported():
    m = mask_target(PPTBF.render(GOAL, 32), "goal")
    problem = MaskProblem(PPTBF, m, NonFiniteLoss(StandInPerceptual(), m.mask), budget=60.0, progress=False)
    x = PPTBF.space.normalize(GOAL)
    best_x, best_f = exact_adam(problem, x, 1.0, ExactOptions(steps=3, real_every=1))
    assert np.array_equal(best_x, x) and best_f == 1.0 and not problem.history
    assert len(problem.notices) == 3 and all("skipped" in n for n in problem.notices)
