"""Fixed noise sources: seamless on the torus, deterministic, seeded, resolution independent."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from diffproxy import filters
from diffproxy.filters.noise import cells, clouds, linear_gradient, perlin, white_noise
from filter_cases import cases_for, run_gradcheck

SOURCES = ["perlin", "clouds", "white_noise", "cells", "linear_gradient"]
SEAM_PARAMS = {
    "perlin": [{"scale": 1}, {"scale": 5}, {"scale": 13, "seed": 7}],
    "clouds": [{}, {"scale": 3, "octaves": 8, "roughness": 0.7, "seed": 3}],
    "white_noise": [{"scale": 128}, {"scale": 128, "seed": 9}],  # one value per pixel (cells: see below)
    "cells": [{}, {"scale": 3, "jitter": 0.4}, {"scale": 11, "mode": "edges", "seed": 2}],
    "linear_gradient": [{}, {"tiling": 3, "direction": "diagonal"}, {"direction": "antidiagonal", "seed": 5}],
}


def render(name: str, params: dict, res: int = 128) -> np.ndarray:
    out = filters.get(name)({}, params, res)
    assert out.shape == (1, 1, res, res)
    return out[0, 0].double().numpy()


@pytest.mark.parametrize("case", cases_for("clouds", "cells"), ids=lambda c: c.id)
def test_gradcheck_in_the_float_parameters(case):
    run_gradcheck(case)


@pytest.mark.parametrize("name", SOURCES)
def test_sources_are_fixed_and_seeded(name):
    fdef = filters.get(name)
    assert not fdef.optimizable and not fdef.inputs and fdef.space["seed"].kind == "int"


@pytest.mark.parametrize("name,params", [(n, p) for n in SOURCES for p in SEAM_PARAMS[n]])
def test_no_seam_on_the_torus(name, params):
    img = render(name, params)
    for a in (img, img.T):
        interior = np.abs(np.diff(a, axis=1)).mean()
        seam = np.abs(a[:, 0] - a[:, -1]).mean()
        assert seam <= 2.0 * interior + 0.01, (seam, interior)


@pytest.mark.parametrize("name", SOURCES)
def test_in_range_varied_deterministic_and_seed_dependent(name):
    a = render(name, {"seed": 4}, 64)
    assert 0.0 <= a.min() and a.max() <= 1.0 and a.std() > 0.02
    np.testing.assert_array_equal(a, render(name, {"seed": 4}, 64))
    if name != "linear_gradient":
        assert np.abs(a - render(name, {"seed": 5}, 64)).mean() > 0.02


@pytest.mark.parametrize("name,params", [("perlin", {"scale": 6}), ("clouds", {"octaves": 4}),
                                         ("cells", {"scale": 5}), ("linear_gradient", {"tiling": 2})])
def test_resolution_independent(name, params):
    hi = F.avg_pool2d(torch.from_numpy(render(name, params, 256))[None, None], 4)[0, 0].numpy()
    assert np.abs(hi - render(name, params, 64)).mean() < 0.02


def test_white_noise_lives_on_its_grid():
    a, b = white_noise(256, scale=64).double(), white_noise(64, scale=64).double()
    torch.testing.assert_close(F.avg_pool2d(a, 4), b)
    assert abs(b.mean().item() - 0.5) < 0.05


def test_sawtooth_gradient_is_a_ramp_repeating_with_its_tiling():
    ramp = linear_gradient(16, 1, "horizontal", "sawtooth")[0, 0]
    torch.testing.assert_close(ramp, ((torch.arange(16) + 0.5) / 16).expand(16, 16))
    two = linear_gradient(32, 2, "vertical", "sawtooth")
    torch.testing.assert_close(two, torch.roll(two, 16, dims=-2))
    assert not torch.equal(two, torch.roll(two, 8, dims=-2))


def test_cells_distance_is_zero_at_the_points_and_edges_are_dark_between_cells():
    d = cells(64, scale=4, jitter=0.0)[0, 0]  # points at the cell centres
    assert d[7:9, 7:9].max() < 0.05 and d[0, 0] > 0.6
    e = cells(64, scale=4, jitter=0.0, mode="edges")[0, 0]
    assert e[0, 8] < 0.1 and e[8, 8] > 0.9


def test_clouds_skip_octaves_finer_than_two_pixels():
    torch.testing.assert_close(clouds(16, scale=4, octaves=8), clouds(16, scale=4, octaves=2))
    assert not torch.equal(clouds(64, scale=4, octaves=8), clouds(64, scale=4, octaves=2))
    torch.testing.assert_close(clouds(32, scale=4, octaves=1), perlin(32, scale=4))
