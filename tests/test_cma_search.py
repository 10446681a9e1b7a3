"""ResumableCMA: its state is numbers only and restores the strategy exactly, even off the bounds."""

import json

import numpy as np
import pytest

from diffproxy.search import CMAProgress, ResumableCMA, run_cmaes
from diffproxy.errors import CheckpointError


def _loss(xs):
    return (np.asarray(xs) + 0.3).sum(axis=1)   # optimum beyond the lower bound: the mean leaves [0, 1]


def _generations(es, n):
    for _ in range(n):
        xs = es.ask()
        es.tell(xs, _loss(xs))
    return es


def test_restored_strategy_continues_exactly_where_it_left_off():
    whole = _generations(ResumableCMA([0.5, 0.4, 0.6], seed=3), 30)
    first = _generations(ResumableCMA([0.5, 0.4, 0.6], seed=3), 18)
    saved = json.loads(json.dumps(first.state()))
    assert min(saved["mean"]) < 0.0          # the state a plain restart from the mean could not take
    resumed = _generations(ResumableCMA.restore(saved), 12)
    np.testing.assert_array_equal(resumed.es.mean, whole.es.mean)
    assert resumed.es.sigma == whole.es.sigma and resumed.evaluations == whole.evaluations
    np.testing.assert_array_equal(resumed.ask(), whole.ask())


def test_candidates_stay_inside_the_unit_cube():
    es = _generations(ResumableCMA([0.05, 0.95], seed=1), 10)
    xs = es.ask()
    assert xs.min() >= 0.0 and xs.max() <= 1.0


def test_an_edited_or_broken_state_is_refused():
    state = _generations(ResumableCMA([0.5, 0.5], seed=2), 4).state()
    with pytest.raises(CheckpointError, match="does not replay"):
        ResumableCMA.restore({**state, "mean": [0.1, 0.1]})
    with pytest.raises(CheckpointError, match="unusable"):
        ResumableCMA.restore({k: v for k, v in state.items() if k != "told"})
    with pytest.raises(CheckpointError, match="saved step size"):
        ResumableCMA.restore({**state, "sigma": state["sigma"] * 2})


def _clock_of_evaluations(calls):
    return lambda: float(sum(calls))          # one "second" per candidate evaluated


def test_run_cmaes_spends_the_budget_keeps_the_best_and_records_every_generation():
    calls, saves = [], []

    def evaluate(xs):
        calls.append(len(xs))
        return _loss(xs)

    out = run_cmaes(evaluate, CMAProgress.start([0.5, 0.5], seed=0), _clock_of_evaluations(calls), 60.0,
                    lambda p, now: saves.append(now))
    assert sum(calls) >= 60 and sum(calls) - calls[-1] < 60          # stopped at the first reading past the budget
    assert len(out.history) == len(calls) == len(saves) and not any(saves)
    assert [h.best for h in out.history] == sorted([h.best for h in out.history], reverse=True)
    assert out.best_f == out.history[-1].best == min(h.loss for h in out.history) == float(_loss([out.best_x])[0])
    assert out.strategy.evaluations == sum(calls) and out.strategy.seed == 1


def test_run_cmaes_resumed_from_json_continues_the_same_search():
    whole_calls, calls = [], []

    def counted(log):
        return lambda xs: log.append(len(xs)) or _loss(xs)

    whole = run_cmaes(counted(whole_calls), CMAProgress.start([0.5, 0.4], 5), _clock_of_evaluations(whole_calls),
                      80.0, lambda p, now: None)
    first = run_cmaes(counted(calls), CMAProgress.start([0.5, 0.4], 5), _clock_of_evaluations(calls), 40.0,
                      lambda p, now: None)
    resumed = run_cmaes(counted(calls), CMAProgress.from_json(json.loads(json.dumps(first.to_json()))),
                        _clock_of_evaluations(calls), 80.0, lambda p, now: None)
    assert calls == whole_calls and resumed.best_f == whole.best_f
    np.testing.assert_array_equal(resumed.best_x, whole.best_x)
    assert [h.loss for h in resumed.history] == [h.loss for h in whole.history]


def test_run_cmaes_restarts_a_converged_strategy_and_saves_on_ctrl_c():
    stops, saves, starts = iter([False, True]), [], []

    class Interrupt:                   # evaluates two generations, then the user presses Ctrl-C
        n = 0

        def __call__(self, xs):
            self.n += 1
            if self.n == 3:
                raise KeyboardInterrupt
            return _loss(xs)

    progress = CMAProgress.start([0.5, 0.5], 0)
    progress.strategy.stop = lambda: next(stops)      # the first strategy converges after one generation
    with pytest.raises(KeyboardInterrupt):
        run_cmaes(Interrupt(), progress, lambda: 0.0, 1.0, lambda p, now: saves.append(now),
                  restart=lambda r: starts.append(r) or np.array([0.2, 0.8]))
    assert starts == [1] and progress.restarts == 1 and progress.strategy.seed == 2
    assert progress.strategy.x0 == [0.2, 0.8] and saves == [False, False, True] and len(progress.history) == 2
