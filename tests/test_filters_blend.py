"""Blend: gradients, tileability, and each mode's formula on known values."""

import pytest
import torch

from diffproxy.errors import ParamError
from diffproxy.filters.blend import MODES, blend
from filter_cases import cases_for, check_roll_commutes, run_gradcheck

CASES = cases_for("blend")


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_gradcheck(case):
    run_gradcheck(case)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_commutes_with_roll(case):
    check_roll_commutes(case)


def test_all_twelve_modes_have_a_case():
    assert {c.params["mode"] for c in CASES} == set(MODES) and len(MODES) == 12


FG, BG = 0.25, 0.6
EXPECTED = {
    "copy": FG, "add": FG + BG, "subtract": BG - FG, "multiply": FG * BG, "add_sub": BG + 2 * FG - 1,
    "max": BG, "min": FG, "switch": FG, "divide": 1.0, "overlay": 1 - 2 * (1 - FG) * (1 - BG),
    "screen": 1 - (1 - FG) * (1 - BG), "soft_light": 2 * FG * BG + BG * BG * (1 - 2 * FG),
}


@pytest.mark.parametrize("mode", list(EXPECTED))
def test_mode_formula(mode):
    fg, bg = torch.full((1, 1, 4, 4), FG), torch.full((1, 1, 4, 4), BG)
    torch.testing.assert_close(blend(fg, bg, mode), torch.full_like(fg, min(EXPECTED[mode], 1.0)))


def test_opacity_and_mask_weight_the_result():
    fg, bg = torch.full((1, 3, 4, 4), 0.8), torch.full((1, 3, 4, 4), 0.2)
    torch.testing.assert_close(blend(fg, bg, "copy", 0.0), bg)
    torch.testing.assert_close(blend(fg, bg, "copy", 0.25), torch.full_like(bg, 0.35))
    mask = torch.zeros(1, 1, 4, 4)
    mask[..., :2] = 1.0
    out = blend(fg, bg, "copy", 1.0, mask)
    assert torch.allclose(out[..., :2], fg[..., :2]) and torch.allclose(out[..., 2:], bg[..., 2:])
    # switch is an opacity switch: the mask does not apply
    torch.testing.assert_close(blend(fg, bg, "switch", 1.0, mask), fg)


def test_gray_foreground_broadcasts_over_colour_background():
    fg = torch.full((1, 1, 4, 4), 0.5)
    bg = torch.rand(1, 3, 4, 4)
    out = blend(fg, bg, "multiply")
    assert out.shape == (1, 3, 4, 4)
    torch.testing.assert_close(out, bg * 0.5)


def test_result_is_clamped_and_unknown_mode_named():
    x = torch.full((1, 1, 4, 4), 0.9)
    assert blend(x, x, "add").max() == 1.0
    with pytest.raises(ParamError, match="mode 'burn'"):
        blend(x, x, "burn")
