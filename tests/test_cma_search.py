"""ResumableCMA: its state is numbers only and restores the strategy exactly, even off the bounds."""

import json

import numpy as np
import pytest

from diffproxy.search import ResumableCMA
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
