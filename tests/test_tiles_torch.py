"""The exact torch brick and tile generators at the ends of their ranges (zero gaps and bevels,
counts of 1 and the maximum): finite images equal to numpy's, and finite gradients; and a batch's
gradients equal to its items' own."""

import numpy as np
import pytest
import torch

from diffproxy import generators

RES = 32
# Counts of 1 and the maximum. The tile generators skip the mixed pairs: one tile as wide as the
# image but 1/64 of it high, at scale 2 and a full turn of rotation, reaches 64 rows of tiles,
# and gathering them takes seconds (their gather is exact at any reach: tests/test_tile.py).
COUNTS = {"brick": ((1, 1), (1, 64), (64, 1), (64, 64)), "tile_paraboloid": ((1, 1), (64, 64)),
          "tile_brick": ((1, 1), (64, 64))}

# Per generator: named cases of continuous values (raw units); unnamed parameters take an end of
# their range (`low` / `high`) or their default, as the case's first entry says.
CASES = {
    "brick": {
        "low ends, full height": ("low", {"height_max": 1.0}),
        "high ends": ("high", {"gap": 0.3}),
        "zero gap and bevel": ("default", {"gap": 0.0, "bevel": 0.0}),
    },
    "tile_paraboloid": {
        "high ends, nothing masked": ("high", {"random_mask": 0.0}),
        "low ends, unit scale": ("low", {"scale": 1.0}),
    },
    "tile_brick": {
        "high ends, nothing masked": ("high", {"random_mask": 0.0, "interstice_x": 0.0, "interstice_y": 0.0}),
        "zero bevel and interstices": ("low", {"scale": 1.0}),
    },
}


def case_params(g, base: str, overrides: dict) -> dict[str, float]:
    floats = [s for s in g.space if s.kind == "float"]
    return {s.name: float(overrides.get(s.name, getattr(s, base))) for s in floats}


@pytest.mark.parametrize("name, case", [(n, c) for n, cases in CASES.items() for c in cases])
def test_range_ends_give_finite_images_and_gradients_equal_to_numpy(name, case):
    g = generators.get(name)
    counts = [s.name for s in g.space if s.kind == "int"]
    values = case_params(g, *CASES[name][case])
    weights = torch.rand(RES, RES, generator=torch.Generator().manual_seed(0))
    for count_values in COUNTS[name]:
        discrete = dict(zip(counts, count_values))
        leaves = {k: torch.tensor(v, requires_grad=True) for k, v in values.items()}
        img = g.render_torch({**leaves, **discrete}, RES, seed=3)
        (img * weights).sum().backward()
        where = (case, discrete)
        assert torch.isfinite(img).all(), where
        for k, v in leaves.items():
            assert v.grad is not None and torch.isfinite(v.grad), (k, where)
        want = g.render({**values, **discrete}, RES, seed=3)
        assert want.max() > 0.5 and np.abs(img.detach().numpy() - want).max() <= 1e-3, where


def test_zero_gap_still_has_a_gap_gradient():
    # At gap 0 the joints are edges of zero width; widening them darkens the wall, and the box
    # filter says so by a negative gradient rather than a zero one.
    g = generators.get("brick")
    gap = torch.tensor(0.0, requires_grad=True)
    img = g.render_torch({"gap": gap, "bevel": 0.0, "bricks_x": 4, "bricks_y": 8}, 64)
    img.mean().backward()
    assert img.mean() > 0.5 and gap.grad < -0.1


def test_zero_size_tiles_give_finite_gradients():
    # Tiles of scale 0 have no area. The numpy render still lights a pixel where such a tile's
    # centre falls exactly on a pixel centre (float64 ties), so this case checks finiteness only.
    g = generators.get("tile_brick")
    scale = torch.tensor(0.0, requires_grad=True)
    img = g.render_torch({"scale": scale, "x_amount": 64, "y_amount": 64}, RES)
    img.sum().backward()
    assert torch.isfinite(img).all() and torch.isfinite(scale.grad)


@pytest.mark.parametrize("name", sorted(CASES))
def test_batch_gradients_match_one_at_a_time(name):
    # The torch tile engine gathers a batch's candidate tiles over its widest reach and brick
    # gathers rows per item: each item's gradient must still be its own.
    g = generators.get(name)
    samples = g.space.sample(4, seed=5)
    samples[1] = {**samples[1], **{s.name: samples[0][s.name] for s in g.space if s.kind == "int"}}  # a group of 2
    floats = [s.name for s in g.space if s.kind == "float"]
    weights = torch.rand(RES, RES, generator=torch.Generator().manual_seed(1))
    batch = {s.name: torch.tensor([float(p[s.name]) for p in samples], requires_grad=s.name in floats)
             for s in g.space}
    (g.render_torch(batch, RES, seed=2) * weights).sum().backward()
    for b, p in enumerate(samples):
        leaves = {k: torch.tensor(float(p[k]), requires_grad=True) for k in floats}
        (g.render_torch({**p, **leaves}, RES, seed=2) * weights).sum().backward()
        for k in floats:
            want = leaves[k].grad.item()
            assert abs(batch[k].grad[b].item() - want) <= 1e-4 * (1.0 + abs(want)), (k, b)
