import numpy as np
import pytest

from diffproxy.search import coordinate_descent, joint_blocks, spec_values
from diffproxy.params import ParamSpec

COUNT = ParamSpec("count", "int", low=1, high=64, default=4, artist_low=2, artist_high=6)
SHIFT = ParamSpec("shift", "int", low=0, high=10, default=0, artist_low=0, artist_high=4)
WIDTH = ParamSpec("width", "float", low=0.0, high=1.0, default=0.5)
FIXED = ParamSpec("fixed", "float", low=0.0, high=1.0, default=0.5, artist_low=0.5, artist_high=0.5)


def coupled(x: np.ndarray) -> np.ndarray:
    """Lowest at (3, 3) of a 5×5 integer grid; from (0, 0) every one-column move is worse than staying."""
    a, b = np.rint(x[:, 0] * 4), np.rint(x[:, 1] * 4)
    return np.where((a == 3) & (b == 3), 0.0, np.where((a == 0) & (b == 0), 1.0, 2.0))


def test_joint_blocks_group_a_nodes_counts_within_the_limit():
    specs, nodes = [COUNT, WIDTH, SHIFT, COUNT, FIXED], ["a", "a", "a", "b", "b"]
    sizes = [len(spec_values(s, 0.5, floats=5)) for s in specs]
    assert sizes == [5, 5, 5, 5, 0]
    assert joint_blocks(specs, nodes, sizes, joint_limit=25) == [[0, 2], [1], [3]]
    assert joint_blocks(specs, nodes, sizes, joint_limit=24) == [[0], [1], [2], [3]]   # grid too big: one at a time


def test_joint_scan_leaves_a_coupled_optimum_that_single_moves_cannot():
    grid = np.linspace(0, 1, 5)
    start = np.zeros(2)
    x, best, sweeps = coordinate_descent(start, [[0], [1]], lambda j, v: grid, coupled, 1.0, sweeps=3)
    assert best == 1.0 and np.array_equal(x, start) and sweeps == 1     # stalls, stops after one sweep
    seen = []
    x, best, sweeps = coordinate_descent(start, [[0, 1]], lambda j, v: grid, coupled, 1.0, sweeps=3,
                                         after_block=seen.append)
    assert best == 0.0 and np.allclose(x, [0.75, 0.75])
    assert sweeps == 2 and seen == [0.0, 0.0]                           # the second sweep confirms and stops
    assert np.array_equal(start, np.zeros(2))                           # the caller's start is not modified


def test_coordinate_descent_keeps_the_start_when_nothing_beats_it():
    x, best, _ = coordinate_descent(np.array([0.75, 0.75]), [[0, 1]], lambda j, v: np.linspace(0, 1, 5), coupled,
                                    0.0, sweeps=2)
    assert best == 0.0 and np.allclose(x, 0.75)
    x, best, sweeps = coordinate_descent(np.zeros(2), [[0]], lambda j, v: np.empty(0), coupled, 1.0, sweeps=2)
    assert best == 1.0 and sweeps == 1                                  # no candidates: nothing to try


def test_spec_values_cover_ranges_radii_floats_and_fixed():
    assert np.allclose(spec_values(COUNT, 0.0) * COUNT.span + 2, [2, 3, 4, 5, 6])
    at_five = (5 - 2) / COUNT.span
    assert np.allclose(spec_values(COUNT, at_five, radius=1) * COUNT.span + 2, [4, 5, 6])
    assert np.allclose(spec_values(COUNT, 1.0, radius=2) * COUNT.span + 2, [4, 5, 6])   # clipped to the range
    assert np.allclose(spec_values(WIDTH, 0.3, floats=3), [0.0, 0.5, 1.0])
    assert len(spec_values(WIDTH, 0.3)) == 0 and len(spec_values(FIXED, 0.5, floats=11)) == 0


@pytest.mark.parametrize("blocks", [[[0], [1]], [[0, 1]]])
def test_each_block_reports_the_best_so_far(blocks):
    seen = []
    smooth = lambda x: ((x - 0.5) ** 2).sum(1)   # noqa: E731
    coordinate_descent(np.zeros(2), blocks, lambda j, v: np.linspace(0, 1, 3), smooth, 0.5, sweeps=1,
                       after_block=seen.append)
    assert len(seen) == len(blocks) and seen == sorted(seen, reverse=True) and seen[-1] == 0.0
