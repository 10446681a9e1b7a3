"""Normal from height, emboss, ambient occlusion."""

import math

import pytest
import torch
import torch.nn.functional as F

from diffproxy.filters.height import ambient_occlusion, emboss, normal
from filter_cases import cases_for, check_roll_commutes, run_gradcheck

CASES = cases_for("normal", "emboss", "ambient_occlusion")


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_gradcheck(case):
    run_gradcheck(case)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_commutes_with_roll(case):
    check_roll_commutes(case)


def bump(res: int) -> torch.Tensor:
    """A smooth periodic bump peaking at the image centre, the same surface at any resolution."""
    c = torch.cos(2 * math.pi * (torch.arange(res, dtype=torch.float64) + 0.5) / res)
    return (0.5 - 0.2 * (c[:, None] + c[None, :]))[None, None]


def test_flat_height_gives_the_flat_normal():
    n = normal(torch.full((1, 1, 8, 8), 0.3))
    torch.testing.assert_close(n, torch.tensor([0.5, 0.5, 1.0]).view(1, 3, 1, 1).expand_as(n))


def test_normal_leans_away_from_the_slope_and_conventions_flip_green():
    h = bump(32)
    gl, dx = normal(h, 4.0, "opengl"), normal(h, 4.0, "directx")
    torch.testing.assert_close(gl[:, 1], 1 - dx[:, 1])
    torch.testing.assert_close(gl[:, [0, 2]], dx[:, [0, 2]])
    # left of the peak (height rises to the right) the normal points left: red < 0.5
    assert gl[0, 0, 0, 8] < 0.5 and gl[0, 0, 0, 24] > 0.5
    # above the peak (rows before it) the surface faces up the image: OpenGL green > 0.5
    assert gl[0, 1, 8, 0] > 0.5 and gl[0, 1, 24, 0] < 0.5
    torch.testing.assert_close((2 * gl - 1).norm(dim=1), torch.ones(1, 32, 32, dtype=h.dtype))


def test_normal_is_resolution_independent():
    lo, hi = normal(bump(64), 8.0), F.avg_pool2d(normal(bump(256), 8.0), 4)
    assert (lo - hi).abs().max() < 0.01
    assert (lo - 0.5).abs().max() > 0.05  # and it is not flat


def test_emboss_lights_slopes_facing_the_light():
    base = torch.full((1, 1, 32, 32), 0.5, dtype=torch.float64)
    torch.testing.assert_close(emboss(base, torch.full_like(base, 0.2)), base)
    lit = emboss(base, bump(32), 8.0, light_angle=0.5)  # light from −x
    assert lit[0, 0, 0, 8] > 0.5 > lit[0, 0, 0, 24]  # the left flank faces −x


def test_ambient_occlusion_darkens_pits_only():
    h = torch.full((1, 1, 32, 32), 0.6)
    torch.testing.assert_close(ambient_occlusion(h), torch.ones_like(h))
    h[..., 16, 16] = 0.0
    ao = ambient_occlusion(h, radius=16.0, intensity=2.0)
    assert ao[..., 16, 16] < 0.2 and ao[..., 0, 0] == 1.0
