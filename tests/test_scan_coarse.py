"""The polish's coarse-first scan blocks: a block of many candidates is ranked at a coarse resolution
and only its best few are scored at the scan's own; the scan's best must survive that."""

import dataclasses

import numpy as np
import pytest
import torch

from diffproxy.errors import DiffproxyError
from diffproxy.graph import load_graph
from diffproxy.optimize import get_preset
from diffproxy.optimize.problem import Problem
from diffproxy.optimize.scan import CoarseFirst, coordinate_scan

PRESET = dataclasses.replace(get_preset("fast"), res=32, scales=(32,), init_batch=4)
TRUTH, START = (6, 16), (5, 17)
DECOYS = ((4, 15), (7, 18))        # the coarse loss ranks these above the truth


@pytest.fixture
def problem(backbone, monkeypatch):
    """red_brick with a stand-in objective: fine = squared count distance to TRUTH; coarse = the same,
    minus 100 at the decoys (so the truth is third there). Records each call's resolution and rows."""
    graph = load_graph("red_brick")
    graph.set_params("bricks", dict(zip(("bricks_x", "bricks_y"), START)))
    prob = Problem(graph, torch.zeros(1, 3, 32, 32), PRESET, backbone)
    refs = prob.evaluator.parameters().refs_g
    cols = [next(j for j, r in enumerate(refs) if r.name == n) for n in ("bricks_x", "bricks_y")]
    prob.calls = []

    def objective(theta, res=None, supersample=False, drawn_at=None):
        g = theta.theta_g.detach().double().numpy()
        counts = [tuple(round(refs[j].spec.artist_low + row[j] * refs[j].spec.span) for j in cols) for row in g]
        prob.calls.append((res, len(counts)))
        assert drawn_at == (32 if res == 16 else None)         # the coarse ranking draws at the scan's 32²
        fine = np.array([float(np.square(np.subtract(c, TRUTH)).sum()) for c in counts])
        return fine - 100.0 * np.array([c in DECOYS for c in counts]) if res == 16 else fine

    monkeypatch.setattr(prob, "objective", objective)
    return prob


def _counts(prob):
    p = prob.graph.params("bricks")
    return p["bricks_x"], p["bricks_y"]


def _scan(prob, coarse):
    return coordinate_scan(prob, prob.evaluator.parameters(), radius=2, floats=0, sweeps=3, joint_limit=64,
                           coarse=coarse)


def test_coarse_first_finds_the_full_scans_best_while_it_ranks_among_the_confirmed(problem):
    full = _scan(problem, None)
    assert _counts(problem) == TRUTH
    fine_full = sum(n for res, n in problem.calls if res is None)
    problem.graph.set_params("bricks", dict(zip(("bricks_x", "bricks_y"), START)))
    problem.calls.clear()
    found = _scan(problem, CoarseFirst(16, 3))
    assert _counts(problem) == TRUTH and found.best_loss == full.best_loss == 0.0
    fine = [n for res, n in problem.calls if res is None]
    assert sum(n for res, n in problem.calls if res == 16) >= 25       # the 5 × 5 block ranked coarsely …
    assert max(fine) <= 3 and sum(fine) < fine_full                     # … and at most 3 of it scored fine


def test_a_candidate_the_coarse_ranking_leaves_out_is_never_chosen(problem):
    found = _scan(problem, CoarseFirst(16, 2))       # only the two decoys are confirmed: both worse than the start
    assert _counts(problem) == START and found.best_loss == found.initial_loss == 2.0


def test_a_block_of_few_candidates_is_scored_at_the_scans_resolution_only(problem):
    _scan(problem, CoarseFirst(16, 13))              # 25 candidates are not more than twice 13
    assert _counts(problem) == TRUTH and all(res is None for res, _ in problem.calls)


@pytest.mark.parametrize("field, bad, says", [("polish_confirm", 0, "≥ 1"), ("polish_confirm", 2.0, "≥ 1"),
                                              ("polish_coarse_res", True, "≥ 1 or None")])
def test_a_bad_coarse_setting_is_one_clear_error(field, bad, says):
    with pytest.raises(DiffproxyError, match=f"preset 'fast': {field} must be a whole number {says}, not {bad!r}"):
        dataclasses.replace(PRESET, **{field: bad})
