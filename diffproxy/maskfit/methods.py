"""The four mask-fitting methods, each a function of one `MaskProblem` that returns why it stopped.

`proxy` (Hu et al.'s approach): score many artist-prior samples through the differentiable proxy,
refine the best few with Adam on the relaxed θ (discrete parameters continuous, rounded when
rendered), and keep the best real render among the candidates, periodic checks and final θ.
`cmaes`: CMA-ES (`cma`) over every free parameter in normalised units, rounding at render time,
restarted from a prior sample when it converges. `powell`: an exhaustive sweep over each discrete
parameter in turn alternating with Powell's method (`scipy.optimize`) on the continuous ones, as
Hu et al. run their gradient-free baseline, until a round no longer improves. `exact` (`exact.py`):
a prior screen and discrete sweeps scored cheaply at a low resolution, then Adam on the continuous
parameters of the best starts through the generator's exact torch version (`render_torch`).

Both gradient-free methods search the real generator directly and run until the budget is spent
(`OutOfTime` from the problem); all methods start the coverage parameter at the target's value.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
import torch._dynamo  # noqa: F401  (torch.optim loads it on first use, seconds that must not eat a budget)
from scipy.optimize import minimize
from torch import nn

from ..errors import CheckpointError
from ..search import AdamSnapshot, CMAProgress, coordinate_descent, run_adam, run_cmaes, score_samples
from .exact import exact_search
from .loss import MaskLoss
from .problem import CONVERGED, MaskProblem, OutOfTime

POWELL_XTOL = 1e-2         # normalised units: finer steps barely move a PPTBF mask
POWELL_FTOL = 1e-3
POWELL_SWEEPS = 2          # Powell direction-set sweeps per round before the discrete search again


@dataclass(frozen=True)
class ProxyOptions:
    """How `proxy` spends its time (the run also ends when the budget does)."""

    samples: int = 256       # init-search candidates scored through the proxy
    batch: int = 32
    search_share: float = 0.25  # the init search stops (after its first batch) at this share of the budget
    restarts: int = 4        # best candidates refined by Adam (each also scored by the real generator)
    steps: int = 300
    lr: float = 0.03
    real_every: int = 50     # Adam steps between real evaluations of the current θ


def _init_search(problem: MaskProblem, proxy: nn.Module, loss: MaskLoss, seed: int, o: ProxyOptions,
                 device: torch.device | str) -> np.ndarray:
    """The `restarts` best of the start θ and `samples` prior draws by proxy loss, also scored for real."""
    candidates = np.concatenate([problem.start[None], problem.sample(o.samples, seed)])

    def score(chunk: np.ndarray) -> np.ndarray:
        return loss(proxy(torch.tensor(chunk, dtype=torch.float32, device=device))).double().cpu().numpy()

    with torch.no_grad():
        searched = score_samples(candidates, score, o.batch, lambda: problem.now() >= o.search_share * problem.budget,
                                 lambda _, losses: problem.log_proxy("init", float(losses.min())))
    top = candidates[searched.top(o.restarts)]
    try:
        problem.evaluate(top, "init")
    except OutOfTime:
        pass
    return top


class _RunStateStore:
    """Adam's snapshot kept in the fit's method state (`run.json`), written when the problem's own
    checkpoint is due: the moments, the step and the history rows always leave together, so a
    killed or interrupted fit resumes at the very step its history ends with. `starting(step)` marks
    where the problem's history stood when a step began: a snapshot taken inside that step (Ctrl-C)
    drops the step's rows, which the resumed loop writes again."""

    def __init__(self, problem: MaskProblem, state: dict[str, Any]) -> None:
        self.problem, self.state = problem, state
        self.step_start: tuple[int, int] | None = None   # (step, length of the problem's history then)

    def starting(self, step: int) -> None:
        self.step_start = (step, len(self.problem.history))

    def load(self) -> AdamSnapshot | None:
        return AdamSnapshot.from_json(self.state["optimiser"]) if "optimiser" in self.state else None

    def due(self, _step: int) -> bool:
        return self.problem.checkpoint_due()

    def save(self, snapshot: AdamSnapshot) -> None:
        if self.step_start is not None and self.step_start[0] == snapshot.meta["step"]:
            del self.problem.history[self.step_start[1]:]
        self.state["optimiser"] = snapshot.to_json()
        self.problem.checkpoint(self.state, force=True)


def proxy_adam(problem: MaskProblem, proxy: nn.Module, loss: MaskLoss, state: dict[str, Any], o: ProxyOptions,
               device: torch.device | str) -> str:
    """Adam (`search.run_adam`, a best per restart) on the relaxed θ of every restart at once; fixed
    parameters never move. Updates `state`: `best` is each restart's θ of lowest proxy loss (what the
    final evaluation renders).

    `o.steps` proxy evaluations, each but the last followed by an update (θ after the last one would
    never be scored); the best are scored for real every `real_every` steps. Adam stops in time for
    the final real evaluation of every restart to fit in the budget. Adam's snapshot is saved with
    the fit's progress (`_RunStateStore`), and a resumed fit continues from it.
    """
    theta = torch.tensor(state["theta"], dtype=torch.float32, device=device, requires_grad=True)
    fixed = torch.from_numpy(problem.fixed).to(device)
    ended: list[str] = []   # "budget" once a periodic real evaluation found the budget spent

    def losses() -> dict[str, torch.Tensor]:
        rows = loss(proxy(theta))
        return {"total": rows.sum(), "rows": rows}

    store = _RunStateStore(problem, state) if problem.rundir is not None else None

    def before_step(step: int) -> str | None:
        if store is not None:
            store.starting(step)
        if ended or problem.out_of_time(reserve=len(theta) * problem.seconds_per_evaluation):
            return "budget"
        return None

    def after_evaluation(step: int, best: list[torch.Tensor], values: dict[str, torch.Tensor]) -> None:
        problem.log_proxy("adam", float(values["rows"].detach().double().min()))
        if (step + 1) % o.real_every == 0 and step + 1 < o.steps:
            try:
                problem.evaluate(best[0].detach().double().cpu().numpy(), "adam")
            except OutOfTime:
                ended.append("budget")

    def hold_fixed() -> None:
        theta.grad[:, fixed] = 0

    result = run_adam("adam", [theta], losses, lambda: theta.clamp_(0.0, 1.0), o.steps - 1, o.lr, checkpoint=store,
                      keep_best=True, mask_gradients=hold_fixed, best_per_row=True, before_step=before_step,
                      after_evaluation=after_evaluation, kind="proxy")
    state.pop("optimiser", None)
    state.update(step=result.steps_run, best=theta.detach().double().cpu().tolist())
    return result.stopped or "steps"


def _old_adam_file(problem: MaskProblem) -> bool:
    """Whether the run folder holds the proxy Adam checkpoint file of the version before `_RunStateStore`."""
    return problem.rundir is not None and (problem.rundir.path / "checkpoints" / "proxy_adam.safetensors").exists()


def proxy_search(problem: MaskProblem, *, proxy: nn.Module, perceptual: nn.Module, seed: int = 0,
                 options: ProxyOptions = ProxyOptions(), **_: Any) -> str:
    """Init search and Adam through the proxy (compared at its resolution), final θ scored for real."""
    device = problem.device
    loss = MaskLoss(perceptual, problem.target.at(proxy.res).to(device))
    state = dict(problem.state or {"phase": "search"})
    if state["phase"] == "done":
        return state["stopped"]
    if state["phase"] == "adam" and "optimiser" not in state and ("adam" in state or _old_adam_file(problem)):
        raise CheckpointError("the fit's saved Adam state was written by an earlier version of diffproxy (its "
                              "moments in another format); use --force to start over")
    if state["phase"] == "search":
        state = {"phase": "adam", "theta": _init_search(problem, proxy, loss, seed, options, device).tolist()}
        problem.checkpoint(state, force=True)
    stopped = state.get("stopped") or proxy_adam(problem, proxy, loss, state, options, device)
    state.update(phase="final", stopped=stopped)
    problem.checkpoint(state, force=True)
    problem.evaluate(np.array(state.get("best", state["theta"])), "final", force=True)
    state["phase"] = "done"
    problem.checkpoint(state, force=True)
    return stopped


def cmaes(problem: MaskProblem, *, seed: int = 0, **_: Any) -> str:
    """CMA-ES (`search.run_cmaes`) on the real generator until the budget is spent, restarted from a
    prior sample whenever the strategy converges.

    The strategy and its restarts are checkpointed after every generation (the problem keeps the
    history and the best), so a resumed fit continues the very strategy it left, covariance included.
    """
    free = ~problem.fixed
    state = problem.state or {}
    search = CMAProgress.from_json(state) if "cma" in state else CMAProgress.start(problem.start[free], seed)

    def evaluate(xs: np.ndarray) -> np.ndarray:
        thetas = np.tile(problem.start, (len(xs), 1))
        thetas[:, free] = xs
        return problem.evaluate(thetas, "cmaes")

    def save(p: CMAProgress, force: bool) -> None:   # the strategy only: the problem keeps history and best
        problem.checkpoint({"cma": p.strategy.state(), "restarts": p.restarts}, force)

    run_cmaes(evaluate, search, problem.now, problem.budget, save,
              restart=lambda restarts: problem.sample(1, seed + restarts)[0, free])
    return "budget"


def _discrete_sweep(problem: MaskProblem, x: np.ndarray, fx: float) -> tuple[np.ndarray, float]:
    """Every artist-range value of each discrete parameter in turn, the others held; the best is kept."""
    def others(i: int, value: float) -> np.ndarray:
        s = problem.space.specs[i]
        values = s.integer_grid()
        return values[np.rint(values * s.span) != np.rint(value * s.span)]

    x, fx, _ = coordinate_descent(x, [[i] for i in problem.discrete], others,
                                  lambda candidates: problem.evaluate(candidates, "discrete"), fx, sweeps=1)
    return x, fx


def powell(problem: MaskProblem, **_: Any) -> str:
    """Discrete sweeps alternating with Powell on the continuous parameters, until a round stalls."""
    state = problem.state or {}
    x = np.array(state.get("x", problem.start), dtype=np.float64)
    fx = state["fx"] if "fx" in state else float(problem.evaluate(x, "powell")[0])
    cont = problem.continuous
    while True:
        before = fx
        x, fx = _discrete_sweep(problem, x, fx)
        problem.checkpoint({"x": x.tolist(), "fx": fx})
        if cont:
            def f(xc: np.ndarray, base: np.ndarray = x) -> float:
                theta = base.copy()
                theta[cont] = xc
                return float(problem.evaluate(theta, "powell")[0])

            r = minimize(f, x[cont], method="Powell", bounds=[(0.0, 1.0)] * len(cont),
                         options={"xtol": POWELL_XTOL, "ftol": POWELL_FTOL, "maxiter": POWELL_SWEEPS})
            if r.fun < fx:
                x = x.copy()
                x[cont], fx = r.x, float(r.fun)
        problem.checkpoint({"x": x.tolist(), "fx": fx})
        if before - fx <= CONVERGED * abs(before):
            return "converged"


Method = Callable[..., str]
METHODS: dict[str, Method] = {"proxy": proxy_search, "cmaes": cmaes, "powell": powell, "exact": exact_search}
