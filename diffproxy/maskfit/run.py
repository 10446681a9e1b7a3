"""`fit_mask`: fit PPTBF parameters to a binary mask with one method, start to finish.

    from diffproxy.maskfit import fit_mask
    result = fit_mask("mask.png", out_dir="out/fit", method="proxy", time_budget=120)
    result.params, result.loss, result.iou

With `out_dir` the fit is checkpointed there (Ctrl-C keeps what exists; `resume=True` continues it)
and the folder receives the parameters, the fitted masks, the history and `report.html`.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, get_args

import numpy as np
from torch import nn

from .. import generators
from ..errors import CheckpointError, ParamError
from ..generators.base import Generator
from ..search import HistoryRecord, RunDir
from ..output_folder import check_folder_path
from ..params import Params
from ..validation import check_device, check_seed, check_time_budget
from .exact import ExactOptions
from .loss import MaskLoss
from .methods import METHODS, ProxyOptions
from .outputs import write_outputs
from .problem import Clock, MaskProblem, OutOfTime
from .target import DEFAULT_MAX_RES, MaskTarget, load_mask, mask_target

DEFAULT_BUDGET = 120.0


@dataclass
class FitResult:
    """A fit's best real result, how it got there (history rows: see `MaskProblem`) and where it is."""

    method: str
    params: Params
    loss: float
    iou: float
    coverage_error: float
    seconds: float
    history: list[HistoryRecord]
    stopped: str               # "budget", "steps", "converged", "nan", "interrupted"
    status: str                # "complete" or "interrupted"
    backbone: str
    res: int
    render_seed: int
    target: np.ndarray         # (R, R) binary target at the working resolution
    fitted: np.ndarray         # (R, R) the real mask of `params` at the same resolution
    notices: list[str] = field(default_factory=list)
    out_dir: Path | None = None

    @property
    def evaluations(self) -> int:
        """Real-generator evaluations made."""
        return sum(r.kind == "real" for r in self.history)

    def to_json(self) -> dict[str, Any]:
        """The summary (`fit.json`, `fit-mask --json`): every field but the history and the images."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in ("history", "target", "fitted", "out_dir")} | {"evaluations": self.evaluations}


def _proxy_for(gen: Generator, proxy: nn.Module | str | Path | None, device: str) -> nn.Module:
    """The given proxy, or the shipped one of `gen`; it must share `gen`'s parameter space."""
    from ..proxy import load

    if proxy is None or isinstance(proxy, (str, Path)):
        try:
            proxy = load(gen.name if proxy is None else proxy, device=device)
        except CheckpointError as e:
            raise CheckpointError(f"{e}; method 'proxy' needs a trained {gen.name} proxy (pass one, or use "
                                  f"method cmaes or powell)") from None
    if proxy.space.fingerprint() != gen.space.fingerprint():
        raise CheckpointError(f"the proxy of '{proxy.generator}' does not share the parameter space of "
                              f"generator '{gen.name}'")
    return proxy


def _target(mask: MaskTarget | np.ndarray | str | Path, max_res: int) -> MaskTarget:
    if isinstance(mask, MaskTarget):
        return mask
    if isinstance(mask, np.ndarray):
        return mask_target(mask, "array", max_res)
    return load_mask(mask, max_res)


def _run_key(target: MaskTarget, method: str, seed: int, gen: Generator, render_seed: int,
             backbone: str) -> dict[str, Any]:
    """What identifies a fit: the target's content and source, method, seeds, generator and backbone."""
    digest = hashlib.sha256(target.mask.cpu().numpy().astype(np.uint8).tobytes()).hexdigest()[:16]
    return {"target": digest, "source": target.source, "res": target.res, "method": method, "seed": seed,
            "generator": gen.name, "fingerprint": gen.space.fingerprint(), "render_seed": render_seed,
            "backbone": backbone}


def fit_mask(mask: MaskTarget | np.ndarray | str | Path, out_dir: str | Path | None = None, method: str = "proxy",
             time_budget: float = DEFAULT_BUDGET, seed: int = 0, proxy: nn.Module | str | Path | None = None,
             progress: bool = True, *, generator: str | Generator = "pptbf", perceptual: nn.Module | None = None,
             backbone: str = "auto", max_res: int = DEFAULT_MAX_RES, render_seed: int = 0,
             options: ProxyOptions = ProxyOptions(), resume: bool = False, force: bool = False,
             device: str = "cpu", clock: Clock = "wall", exact_options: ExactOptions = ExactOptions()) -> FitResult:
    """Fit `generator`'s parameters to a binary mask (file, gray array or `MaskTarget`).

    `method`: "proxy" (init search and Adam through `proxy`, default the shipped proxy of the
    generator), "cmaes" or "powell" (the real generator directly), or "exact" (a prior screen and
    sweeps of the real generator scored at a low resolution, then Adam through its exact torch
    version). Every method stops at `time_budget` seconds; the loss is `MaskLoss` on `perceptual`
    (default: a `PerceptualLoss` on `load_backbone(backbone)`) at the target's resolution, capped at
    `max_res`; masks are rendered with `render_seed`; `options` and `exact_options` tune the proxy
    and exact methods. `clock`: what the budget counts, wall seconds or the process's CPU seconds
    (for comparisons on a shared machine).
    """
    if method not in METHODS:
        raise ParamError(f"unknown method '{method}' (known: {', '.join(METHODS)})")
    time_budget = check_time_budget(time_budget)
    if out_dir is not None:
        check_folder_path(out_dir)
    seed, render_seed = check_seed(seed), check_seed(render_seed, "render seed")
    check_device(device)
    if clock not in get_args(Clock):
        raise ParamError(f"unknown clock '{clock}' (known: {', '.join(get_args(Clock))})")
    gen = generators.get(generator) if isinstance(generator, str) else generator
    if method == "exact" and not gen.has_torch:
        raise ParamError(f"method 'exact' needs a generator with an exact torch version; '{gen.name}' has none")
    target = _target(mask, max_res)
    proxy = _proxy_for(gen, proxy, device) if method == "proxy" else None
    if perceptual is None:
        from ..perceptual import PerceptualLoss, load_backbone

        perceptual = PerceptualLoss(load_backbone(backbone, device=device))
    backbone_name = getattr(perceptual, "backbone_name", type(perceptual).__name__)
    key = _run_key(target, method, seed, gen, render_seed, backbone_name)
    rundir = None if out_dir is None else RunDir(out_dir, key, resume, force, kind="fit-mask")
    try:
        return _fit(gen, target, proxy, perceptual, backbone_name, method, time_budget, seed, render_seed,
                    (options, exact_options), rundir, out_dir, progress, device, clock)
    finally:
        if rundir is not None:
            rundir.close()


def _fit(gen: Generator, target: MaskTarget, proxy: nn.Module | None, perceptual: nn.Module, backbone_name: str,
         method: str, time_budget: float, seed: int, render_seed: int, options: tuple[ProxyOptions, ExactOptions],
         rundir: RunDir | None, out_dir: str | Path | None, progress: bool, device: str, clock: Clock
         ) -> FitResult:
    problem = MaskProblem(gen, target, MaskLoss(perceptual, target.mask.to(device)), time_budget, render_seed,
                          rundir, progress, device, clock)
    if proxy is not None and proxy.seed != render_seed:
        problem.notices.append(f"the proxy was trained on generator seed {proxy.seed}; masks are rendered "
                               f"with seed {render_seed}")
    for n in problem.notices:
        print(f"notice: {n}", file=sys.stderr)
    try:
        if problem.status != "complete":
            try:
                problem.stopped = METHODS[method](problem, proxy=proxy, perceptual=perceptual, seed=seed,
                                                  options=options[0], exact_options=options[1])
            except OutOfTime:
                problem.stopped = "budget"
            problem.save("complete")
    except KeyboardInterrupt:
        problem.stopped = "interrupted"
        problem.save("interrupted")
        if problem.best is not None:
            _finish(problem, method, backbone_name, target, out_dir)
        raise
    finally:
        problem.close()
    return _finish(problem, method, backbone_name, target, out_dir)


def _finish(problem: MaskProblem, method: str, backbone: str, target: MaskTarget,
            out_dir: str | Path | None) -> FitResult:
    """The result of the best real evaluation, its outputs written when there is a folder."""
    best = problem.best
    fitted = problem.render([best.params])[0]
    result = FitResult(method, best.params, best.loss, best.iou, best.coverage_error, problem.elapsed,
                       problem.history, problem.stopped, problem.status, backbone, target.res, problem.render_seed,
                       target.mask[0, 0].cpu().numpy(), fitted, target.notices + problem.notices,
                       Path(out_dir) if out_dir is not None else None)
    if out_dir is not None:
        write_outputs(result, problem)
    return result
