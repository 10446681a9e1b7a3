"""Warp, directional warp, transform 2D."""

import pytest
import torch

from diffproxy.filters.sampling import sample_wrapped
from diffproxy.filters.warp import directional_warp, transform_2d, warp
from filter_cases import cases_for, check_roll_commutes, run_gradcheck

CASES = cases_for("warp", "directional_warp", "transform_2d")
IMG = torch.rand(1, 3, 16, 16, generator=torch.Generator().manual_seed(0))


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_gradcheck(case):
    run_gradcheck(case)


@pytest.mark.parametrize("case", [c for c in CASES if c.tileable], ids=lambda c: c.id)
def test_commutes_with_roll(case):
    check_roll_commutes(case)


def test_wrapped_sampling_wraps_and_interpolates():
    img = torch.arange(16.0).view(1, 1, 4, 4)
    x = torch.tensor([[[4.0, -1.0, 0.5]]])
    y = torch.tensor([[[0.0, 5.0, 3.0]]])
    out = sample_wrapped(img, x, y)[0, 0, 0]
    torch.testing.assert_close(out, torch.tensor([0.0, 7.0, 0.5 * (12 + 13)]))


def test_warp_by_a_flat_map_or_zero_intensity_is_identity():
    torch.testing.assert_close(warp(IMG, torch.full((1, 1, 16, 16), 0.7), 10.0), IMG)
    torch.testing.assert_close(warp(IMG, torch.rand(1, 1, 16, 16), 0.0), IMG)


def test_warp_moves_content_uphill():
    ramp = (torch.arange(16.0) / 16).view(1, 1, 1, 16).expand(1, 1, 16, 16)  # slope 1 except the wrap
    dot = torch.zeros(1, 1, 16, 16)
    dot[..., 8, 8] = 1.0
    # a unit slope moves content by intensity reference pixels, i.e. intensity·16/256 pixels here
    out = warp(dot, ramp, 32.0)
    assert out[..., 8, 10].item() == pytest.approx(1.0, abs=1e-5)


def test_directional_warp_by_a_constant_map_is_a_roll():
    ones = torch.ones(1, 1, 16, 16)
    out = directional_warp(IMG, ones, intensity=2 * 256 / 16, angle=0.0)  # 2 pixels along +x
    torch.testing.assert_close(out, torch.roll(IMG, 2, dims=-1))
    out = directional_warp(IMG, ones, intensity=3 * 256 / 16, angle=0.25)  # 3 pixels down the rows
    torch.testing.assert_close(out, torch.roll(IMG, 3, dims=-2), atol=1e-5, rtol=0)


def test_transform_offset_quarter_turn_and_repeats():
    torch.testing.assert_close(transform_2d(IMG), IMG)
    torch.testing.assert_close(transform_2d(IMG, offset_x=0.25), torch.roll(IMG, 4, dims=-1))
    turned = transform_2d(IMG, rotation=0.25)
    torch.testing.assert_close(turned, torch.rot90(IMG, -1, dims=(-2, -1)), atol=1e-5, rtol=0)
    half = transform_2d(IMG, scale_x=0.5, scale_y=0.5)  # two repeats: periodic with half the period
    torch.testing.assert_close(half, torch.roll(half, (8, 8), dims=(-2, -1)), atol=1e-5, rtol=0)


def test_transform_prefilters_when_shrinking():
    noise = torch.rand(1, 1, 64, 64, generator=torch.Generator().manual_seed(3))
    small = transform_2d(noise, scale_x=0.25, scale_y=0.25)
    assert small.std() < 0.6 * noise.std()  # averaged, not aliased point samples
