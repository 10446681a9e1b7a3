"""Brick Generator: counts, bonds, mortar, bevel, middle size, slope and per-brick randomness."""

import numpy as np
import pytest

from diffproxy import generators

# Flat, evenly sized, untextured bricks: the base every test varies one parameter from.
PLAIN = {"offset": 0.0, "gap": 0.1, "bevel": 0.0, "middle_size_x": 0.5, "middle_size_y": 0.5,
         "height_variation": 0.0, "slope": 0.0}


def render(res: int = 256, seed: int = 0, **params) -> np.ndarray:
    return generators.get("brick").render({**PLAIN, **params}, res, seed).astype(np.float64)


def spectrum(profile: np.ndarray) -> np.ndarray:
    return np.abs(np.fft.rfft(profile - profile.mean()))


def dominant_frequency(profile: np.ndarray) -> int:
    return int(np.argmax(spectrum(profile)[1:]) + 1)


def brick_values(img: np.ndarray) -> set[float]:
    """The distinct luminances of flat brick interiors: pixels equal to their four neighbours."""
    flat = np.ones(img.shape, bool)
    for axis in (0, 1):
        for step in (-1, 1):
            flat &= np.abs(img - np.roll(img, step, axis=axis)) < 1e-6
    values, counts = np.unique(np.round(img[flat & (img > 0.02)], 4), return_counts=True)
    return set(values[counts >= 100].tolist())


@pytest.mark.parametrize("cols, rows", [(3, 5), (4, 8), (7, 13), (16, 32)])
def test_brick_counts_are_the_dominant_frequencies(cols, rows):
    img = render(bricks_x=cols, bricks_y=rows, bevel=0.5)
    assert dominant_frequency(img.mean(axis=1)) == rows
    assert dominant_frequency(img.mean(axis=0)) == cols


def test_offset_half_gives_running_bond():
    # 4 × 8 bricks at 256 px: bricks are 64 px wide and rows 32 px high.
    running = render(bricks_x=4, bricks_y=8, offset=0.5)
    stack = render(bricks_x=4, bricks_y=8, offset=0.0)
    for r in range(7):
        a, b = 32 * r + 8, 32 * (r + 1) + 8  # the same line inside two neighbouring rows
        np.testing.assert_allclose(running[b], np.roll(running[a], 32), atol=1e-5)
        assert np.abs(running[b] - running[a]).max() > 0.5  # the joints really moved
        np.testing.assert_allclose(stack[b], stack[a], atol=1e-5)


def test_wider_gap_means_more_dark_mortar():
    imgs = [render(gap=g, bevel=0.2) for g in (0.02, 0.08, 0.16)]
    means = [i.mean() for i in imgs]
    dark = [(i < 0.05).mean() for i in imgs]
    assert means[0] > means[1] > means[2]
    assert dark[0] < dark[1] < dark[2]


def test_bevel_widens_the_ramp_and_corner_rounding_cuts_corners():
    ramp = [((i > 0.05) & (i < 0.95)).mean() for i in (render(bevel=b) for b in (0.0, 0.2, 0.6))]
    assert ramp[0] < 0.1 < ramp[1] < ramp[2]
    square, round_ = render(bevel=0.2), render(bevel=0.2, corner_rounding=1.0)
    assert round_.mean() < square.mean() - 0.005


def test_bevel_smoothness_keeps_the_ends_and_reshapes_the_ramp():
    linear, smooth = render(bevel=0.6), render(bevel=0.6, bevel_smoothness=1.0)
    assert linear.max() == pytest.approx(smooth.max(), abs=1e-6)
    assert ((smooth > 0.05) & (smooth < 0.95)).mean() < ((linear > 0.05) & (linear < 0.95)).mean()


@pytest.mark.parametrize("axis, name, count", [(1, "middle_size_y", 8), (0, "middle_size_x", 6)])
def test_middle_size_alternates_sizes_in_pairs(axis, name, count):
    """Unequal pairs double the period, so energy appears at half the brick frequency."""
    even = spectrum(render(bricks_x=6, bricks_y=8, bevel=0.3).mean(axis=axis))
    paired = spectrum(render(bricks_x=6, bricks_y=8, bevel=0.3, **{name: 0.3}).mean(axis=axis))
    assert even[count // 2] < 1e-3 * even[count]
    assert paired[count // 2] > 0.2 * paired[count]


def test_changing_a_count_keeps_the_luminance_of_the_bricks_that_remain():
    base = dict(offset=0.5, gap=0.05, height_variation=1.0)
    four, six = (brick_values(render(bricks_x=c, bricks_y=6, **base)) for c in (4, 6))
    assert len(four) >= 20 and four < six
    fewer_rows = brick_values(render(bricks_x=4, bricks_y=9, **base))
    assert four < fewer_rows


def test_height_variation_spreads_brick_luminance_between_min_and_max():
    assert brick_values(render(bricks_x=4, bricks_y=6)) == {1.0}
    values = brick_values(render(bricks_x=4, bricks_y=6, height_variation=1.0, height_min=0.2, height_max=0.9))
    assert len(values) >= 20 and 0.2 <= min(values) and max(values) <= 0.9


def test_slope_ramps_each_brick_down_by_at_most_slope():
    flat = render(bricks_x=4, bricks_y=8, gap=0.01)
    sloped = render(bricks_x=4, bricks_y=8, gap=0.01, slope=0.4)
    bricks = sloped[flat > 0.5] / flat[flat > 0.5]  # the ramp spans [1 − slope, 1] corner to corner
    assert bricks.max() == pytest.approx(1.0, abs=0.02)
    assert bricks.min() == pytest.approx(0.6, abs=0.02)


def test_seed_changes_randomness_but_not_layout():
    a = render(height_variation=1.0, height_min=0.5, seed=1)
    b = render(height_variation=1.0, height_min=0.5, seed=2)
    np.testing.assert_array_equal(a > 0, b > 0)
    assert np.abs(a - b).mean() > 0.05


@pytest.mark.parametrize("smoothness", [0.0, 0.7])
def test_the_profile_away_from_corners_is_the_lower_of_the_two_sides(smoothness):
    # What the torch version renders per brick row and per pixel row: outside the corner quadrant
    # (both distances positive), the box profile equals min(side(dx), side(dy)).
    from diffproxy.generators.brick import rounded_box_profile, side_profile

    rng = np.random.default_rng(0)
    pixel, mortar, bevel = 1 / 64, 0.02, 0.03
    dx, dy = rng.uniform(-0.1, mortar / 2, (2, 4000))
    away = (dx <= 0) | (dy <= 0)
    whole = rounded_box_profile(dx, dy, 0.0, mortar, bevel, smoothness, pixel)
    sides = np.minimum(side_profile(dx, mortar, bevel, smoothness, pixel),
                       side_profile(dy, mortar, bevel, smoothness, pixel))
    np.testing.assert_allclose(sides[away], whole[away], atol=1e-9)
    assert (np.abs(sides - whole)[~away] > 1e-3).any()  # the corner rows do need the whole formula


def test_torch_matches_numpy_with_rounded_corners_smooth_bevels_and_random_offsets():
    # The artist prior keeps corner_rounding, bevel_smoothness and offset_random at 0; the torch
    # version's corner rows and padded batches must match numpy over their whole ranges too.
    import torch

    g = generators.get("brick")
    rng = np.random.default_rng(5)
    samples = [{s.name: (float(rng.uniform(s.low, s.high)) if s.kind == "float" else int(rng.integers(1, 40)))
                for s in g.space} for _ in range(4)]
    batch = {s.name: torch.tensor([float(p[s.name]) for p in samples]) for s in g.space}
    got = g.render_torch(batch, 128, seed=3).numpy()
    for b, p in enumerate(samples):
        assert np.abs(got[b] - g.render(p, 128, seed=3)).max() <= 1e-3, p
