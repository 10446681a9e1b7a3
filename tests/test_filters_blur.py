"""Blur and sharpen."""

import pytest
import torch
import torch.nn.functional as F

from diffproxy.filters.blur import blur, box_taps, sharpen
from filter_cases import cases_for, check_roll_commutes, run_gradcheck

CASES = cases_for("blur", "sharpen")


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_gradcheck(case):
    run_gradcheck(case)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_commutes_with_roll(case):
    check_roll_commutes(case)


def test_box_taps_carry_the_fractional_radius():
    taps = box_taps(torch.tensor([1.25]), 2)[0]
    torch.testing.assert_close(taps, torch.tensor([0.25, 1, 1, 1, 0.25]) / 3.5)


def test_blur_keeps_the_mean_and_constants_and_zero_is_identity():
    x = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    y = blur(x, 37.0)
    torch.testing.assert_close(y.mean(dim=(2, 3)), x.mean(dim=(2, 3)))
    assert y.std() < 0.5 * x.std()
    torch.testing.assert_close(blur(x, 0.0), x)
    const = torch.full((1, 1, 16, 16), 0.3)
    torch.testing.assert_close(blur(const, 50.0), const)


def test_blur_is_resolution_independent():
    g = torch.Generator().manual_seed(1)
    coarse = torch.rand(1, 1, 16, 16, generator=g)
    fine = F.interpolate(coarse, scale_factor=4, mode="nearest")
    a = F.avg_pool2d(blur(fine, 24.0), 4)
    b = blur(coarse, 24.0)
    assert (a - b).abs().mean() < 0.1 * coarse.std()


def test_sharpen_raises_local_contrast_and_keeps_constants():
    x = torch.rand(1, 1, 16, 16, generator=torch.Generator().manual_seed(2)) * 0.4 + 0.3
    assert (sharpen(x, 1.0) - x.mean()).abs().mean() > (x - x.mean()).abs().mean()
    const = torch.full((1, 1, 8, 8), 0.4)
    torch.testing.assert_close(sharpen(const, 3.0), const)
