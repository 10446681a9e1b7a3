"""The best-of-K sample search: batches, the stop, the per-batch hook, best and top-k."""

import numpy as np
import torch

from diffproxy.search import score_samples


def _score(calls):
    def score(chunk):
        calls.append(len(chunk))
        return np.asarray(chunk, dtype=np.float64).sum(axis=1)
    return score


def test_every_candidate_is_scored_in_batches_and_the_best_kept():
    candidates = np.array([[0.9], [0.5], [0.25], [0.75], [0.25], [0.125], [0.125]])
    calls, seen = [], []
    out = score_samples(candidates, _score(calls), 3, after_batch=lambda first, losses: seen.append((first, len(losses))))
    assert calls == [3, 3, 1] and seen == [(0, 3), (3, 3), (6, 1)] and out.scored == 7
    np.testing.assert_array_equal(out.losses, candidates[:, 0])
    assert out.best == 5                                   # the first of equals
    assert out.top(4).tolist() == [5, 6, 2, 4]             # lowest first, equals in the candidates' order


def test_the_stop_is_asked_after_the_first_batch_and_unscored_candidates_are_never_in_the_top():
    calls, asked = [], []
    out = score_samples(np.linspace(1, 0, 10)[:, None], _score(calls), 4, stop=lambda: asked.append(1) or True)
    assert calls == [4] and len(asked) == 1 and out.scored == 4
    assert np.isinf(out.losses[4:]).all() and out.top(6).tolist() == [3, 2, 1, 0]


def test_tensor_candidates_and_a_nan_loss_that_never_wins():
    def score(chunk):
        losses = chunk.sum(dim=1)
        losses[0] = float("nan")
        return losses

    out = score_samples(torch.tensor([[0.5], [0.2], [0.4]]), score, 3)
    assert out.best == 1 and out.top(2).tolist() == [1, 2]
