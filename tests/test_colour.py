"""sRGB → Lab conversion and Lab moments."""

import numpy as np
import pytest
import torch

from diffproxy.colour import lab_moments, srgb_to_lab, srgb_to_linear
from diffproxy.errors import ImageError


def _pixel(r, g, b):
    return torch.tensor([r, g, b], dtype=torch.float64).view(1, 3, 1, 1)


@pytest.mark.parametrize("rgb, lab", [
    ((1.0, 1.0, 1.0), (100.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((1.0, 0.0, 0.0), (53.24, 80.09, 67.20)),     # CIE published sRGB primaries in Lab (D65)
    ((0.0, 1.0, 0.0), (87.73, -86.18, 83.18)),
    ((0.0, 0.0, 1.0), (32.30, 79.19, -107.86)),
])
def test_known_colours(rgb, lab):
    got = srgb_to_lab(_pixel(*rgb))[0, :, 0, 0].numpy()
    assert np.allclose(got, lab, atol=0.05)


def test_matches_scikit_image_on_random_colours():
    color = pytest.importorskip("skimage.color")
    x = torch.rand(1, 3, 16, 16, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    ours = srgb_to_lab(x)[0].permute(1, 2, 0).numpy()
    assert np.abs(ours - color.rgb2lab(x[0].permute(1, 2, 0).numpy())).max() < 0.01


def test_grey_input_is_neutral_and_eotf_is_monotonic():
    lab = srgb_to_lab(torch.full((1, 1, 2, 2), 0.5))
    assert torch.allclose(lab[:, 1:], torch.zeros_like(lab[:, 1:]), atol=1e-3)
    v = torch.linspace(0, 1, 101)
    assert (srgb_to_linear(v).diff() > 0).all()


def test_moments_of_a_two_colour_image():
    black_white = torch.cat([torch.zeros(1, 3, 2, 4), torch.ones(1, 3, 2, 4)], dim=2)
    mean, std = lab_moments(black_white)
    assert torch.allclose(mean[0], torch.tensor([50.0, 0.0, 0.0]), atol=1e-3)
    assert torch.allclose(std[0], torch.tensor([50.0, 0.0, 0.0]), atol=1e-2)


def test_gradient_is_finite_on_a_flat_image():
    x = torch.full((1, 3, 4, 4), 0.3, dtype=torch.float64, requires_grad=True)
    mean, std = lab_moments(x)
    (mean.sum() + std.sum()).backward()
    assert torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0


def test_gradcheck():
    x = (0.1 + 0.8 * torch.rand(1, 3, 3, 3, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(srgb_to_lab, (x,))


def test_bad_shape_is_refused():
    with pytest.raises(ImageError, match="srgb_to_lab"):
        srgb_to_lab(torch.zeros(3, 4, 4))
