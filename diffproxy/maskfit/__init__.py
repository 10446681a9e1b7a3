"""Mask fitting: PPTBF parameters whose mask matches a binary target (issue #6).

    from diffproxy.maskfit import fit_mask
    result = fit_mask("mask.png", out_dir="out/fit", method="proxy", time_budget=120)

`proxy` searches through the differentiable proxy and checks with the real generator; `cmaes` and
`powell` search the real generator directly. All minimise the same `MaskLoss`.
"""

from .exact import ExactOptions
from .loss import MaskLoss, coverage_error
from .methods import METHODS, ProxyOptions
from .problem import MaskProblem, OutOfTime
from .run import DEFAULT_BUDGET, FitResult, fit_mask
from .target import MaskTarget, load_mask, mask_target

__all__ = ["DEFAULT_BUDGET", "ExactOptions", "FitResult", "METHODS", "MaskLoss", "MaskProblem", "MaskTarget",
           "OutOfTime", "ProxyOptions", "coverage_error", "fit_mask", "load_mask", "mask_target"]
