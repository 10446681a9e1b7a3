"""Levels, curve, histogram scan, soft threshold, invert."""

import pytest
import torch

from diffproxy.filters.levels import curve, histogram_scan, invert, levels, soft_threshold
from diffproxy.filters.ramp import ordered_positions
from filter_cases import cases_for, check_roll_commutes, run_gradcheck

CASES = cases_for("levels", "curve", "histogram_scan", "soft_threshold", "invert")
RAMP = torch.linspace(0, 1, 11).view(1, 1, 1, 11)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_gradcheck(case):
    run_gradcheck(case)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_commutes_with_roll(case):
    check_roll_commutes(case)


def test_levels_defaults_are_the_identity_and_bounds_map():
    torch.testing.assert_close(levels(RAMP), RAMP)
    out = levels(RAMP, in_low=0.2, in_high=0.7, out_low=0.1, out_high=0.9)
    assert out[..., 0] == pytest.approx(0.1) and out[..., -1] == pytest.approx(0.9)
    assert out[..., 2].item() == pytest.approx(0.1) and out[..., 7].item() == pytest.approx(0.9)
    assert out[..., 4].item() == pytest.approx(0.1 + 0.8 * 0.4, abs=1e-6)


def test_levels_mid_tone_moves_smoothly_and_low_above_high_inverts():
    assert (levels(RAMP, in_mid=0.3)[..., 1:-1] > RAMP[..., 1:-1]).all()  # mid below 0.5 brightens
    assert (levels(RAMP, in_mid=0.7)[..., 1:-1] < RAMP[..., 1:-1]).all()
    assert levels(RAMP, in_mid=1.0)[..., 5].item() == pytest.approx(0.5**9, rel=1e-4)
    mid = torch.tensor(0.5, requires_grad=True)
    levels(RAMP, in_mid=mid).sum().backward()
    assert mid.grad < 0  # the default is not a dead point for an optimiser
    torch.testing.assert_close(levels(RAMP, in_low=1.0, in_high=0.0), 1 - RAMP)


def test_curve_default_is_identity_and_passes_through_its_anchors():
    steps = torch.tensor([0.0, 1 / 3, 1 / 3, 1 / 3])
    torch.testing.assert_close(curve(RAMP, steps, torch.tensor([0.0, 1 / 3, 2 / 3, 1.0])), RAMP, atol=1e-6, rtol=0)
    steps = torch.tensor([0.1, 0.2, 0.3, 0.4])  # anchors at 0.1, 0.3, 0.6, 1.0
    values = torch.tensor([0.2, 0.9, 0.1, 0.7])
    at = torch.tensor([0.1, 0.3, 0.6, 1.0]).view(1, 1, 1, 4)
    torch.testing.assert_close(curve(at, steps, values), values.view(1, 1, 1, 4))
    assert curve(torch.zeros(1, 1, 1, 1), steps, values).item() == pytest.approx(0.2)  # held before the first


def test_anchor_positions_stay_ordered_in_the_unit_interval():
    steps = torch.rand(100, 4) * 2 - 0.5
    p = ordered_positions(steps)
    assert (p.diff(dim=1) >= 0).all() and (p >= 0).all() and (p <= 1 + 1e-6).all()


def test_histogram_scan_slides_from_black_to_white():
    torch.testing.assert_close(histogram_scan(RAMP), RAMP)
    assert histogram_scan(RAMP, position=0.0).max() == 0
    assert histogram_scan(RAMP, position=1.0).min() == 1
    hard = histogram_scan(RAMP, position=0.5, contrast=1.0)  # a threshold at 0.5
    assert hard[..., :5].max() == 0 and hard[..., 6:].min() == 1


def test_soft_threshold_and_invert():
    out = soft_threshold(RAMP, threshold=0.5, softness=0.2)
    assert out[..., :4].max() == 0 and out[..., 7:].min() == 1 and out[..., 5].item() == pytest.approx(0.5)
    torch.testing.assert_close(invert(RAMP), 1 - RAMP)
