"""Uniform colour, HSL, gradient map, grayscale, channel combine/split."""

import pytest
import torch

from diffproxy import filters
from diffproxy.filters.color import (channel_combine, channel_split, gradient_map, grayscale, hsl, hsl_to_rgb,
                                     rgb_to_hsl, uniform_color)
from filter_cases import cases_for, check_roll_commutes, run_gradcheck

CASES = cases_for("uniform_color", "hsl", "gradient_map", "grayscale", "channel_combine", "channel_split")
EVEN = torch.tensor([0.0, 1 / 3, 1 / 3, 1 / 3])


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_gradcheck(case):
    run_gradcheck(case)


@pytest.mark.parametrize("case", [c for c in CASES if c.inputs], ids=lambda c: c.id)
def test_commutes_with_roll(case):
    check_roll_commutes(case)


def test_uniform_color_is_constant_and_tiles_trivially():
    out = filters.get("uniform_color")({}, {"r": 0.2, "g": 0.4, "b": 0.9}, 16)
    assert out.shape == (1, 3, 16, 16)
    torch.testing.assert_close(out, torch.tensor([0.2, 0.4, 0.9]).view(1, 3, 1, 1).expand(1, 3, 16, 16))
    gray = uniform_color(4, 0.2, 0.4, 0.9, "gray")
    assert gray.shape == (1, 1, 4, 4) and gray[0, 0, 0, 0].item() == pytest.approx(0.2126 * 0.2 + 0.7152 * 0.4 + 0.0722 * 0.9)


def test_hsl_round_trip_and_neutral_defaults():
    rgb = torch.rand(2, 3, 8, 8, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(hsl_to_rgb(*rgb_to_hsl(rgb)), rgb, atol=1e-5, rtol=0)
    torch.testing.assert_close(hsl(rgb), rgb, atol=1e-5, rtol=0)


def test_hsl_shifts_hue_saturation_and_lightness():
    red = torch.tensor([0.8, 0.1, 0.1]).view(1, 3, 1, 1)
    green = hsl(red, hue=0.5 + 1 / 6)  # +1/3 turn
    torch.testing.assert_close(green, torch.tensor([0.1, 0.8, 0.1]).view(1, 3, 1, 1), atol=1e-5, rtol=0)
    gray = hsl(red, saturation=0.0)
    assert torch.allclose(gray, gray[:, :1].expand_as(gray))
    assert hsl(red, lightness=1.0).min() == 1.0 and hsl(red, lightness=0.0).max() == 0.0


def test_gradient_map_default_ramp_is_gray_identity_with_held_ends():
    ramp = torch.linspace(0, 1, 9).view(1, 1, 1, 9)
    cols = torch.linspace(0, 1, 4)[:, None].expand(4, 3)
    torch.testing.assert_close(gradient_map(ramp, EVEN, cols), ramp.expand(1, 3, 1, 9), atol=1e-6, rtol=0)
    steps = torch.tensor([0.25, 0.25, 0.25, 0.0])  # anchors 0.25, 0.5, 0.75, 0.75
    colours = torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 1.0, 1.0]])
    out = gradient_map(ramp, steps, colours)
    torch.testing.assert_close(out[..., 0], colours[0].view(1, 3, 1))  # held below the first anchor
    torch.testing.assert_close(out[..., 4], colours[1].view(1, 3, 1))  # at 0.5
    torch.testing.assert_close(out[..., 8], colours[3].view(1, 3, 1))  # held above the last
    smooth = gradient_map(ramp, EVEN, cols, "smooth")
    assert smooth[0, 0, 0, 1].item() == pytest.approx(1 / 3 * (3 * 0.375**2 - 2 * 0.375**3), abs=1e-6)


def test_grayscale_weights_and_channel_split_combine_round_trip():
    rgb = torch.rand(1, 3, 4, 4)
    torch.testing.assert_close(grayscale(rgb, 1.0, 0.0, 0.0), rgb[:, :1])
    torch.testing.assert_close(grayscale(rgb), rgb.mean(dim=1, keepdim=True))
    parts = [channel_split(rgb, c) for c in "rgb"]
    torch.testing.assert_close(channel_combine(*parts), rgb)
    gray = torch.rand(1, 1, 4, 4)
    assert channel_split(gray, "b") is gray
