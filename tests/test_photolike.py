"""Photo-like targets: each degradation on known images, and the whole maker on an example graph."""


import pytest
import torch

from diffproxy.errors import ParamError
from diffproxy.graph import load_graph
from diffproxy.graph.examples import EXAMPLES_DIR
from diffproxy.photolike import (PhotoLook, gamma, jpeg, photolike_render, relight, rotate_tilt, sample_prior,
                                 scaled_maps, sensor_noise, vignette)

GRAPH_DIR = EXAMPLES_DIR


def _checker(res: int = 32, period: int = 8) -> torch.Tensor:
    y, x = torch.meshgrid(torch.arange(res), torch.arange(res), indexing="ij")
    board = (((x // (period // 2)) + (y // (period // 2))) % 2).float()
    return (0.2 + 0.6 * board).expand(1, 3, res, res).clone()


@pytest.fixture(scope="module")
def brick():
    graph = load_graph(GRAPH_DIR / "red_brick.json")
    graph.set_all_modes("real")
    sample_prior(graph, 7)
    return graph


def test_rotate_tilt_identity_and_periodic_quarter_turn():
    img = _checker()
    assert torch.allclose(rotate_tilt(img, 0.0, 0.0), img, atol=1e-5)
    ramp = torch.linspace(0, 1, 32).expand(1, 3, 32, 32)
    # +90° turns the image as rot90 does (counter-clockwise as displayed), pixel for pixel
    assert torch.allclose(rotate_tilt(ramp, 90.0, 0.0), torch.rot90(ramp, 1, dims=(-2, -1)), atol=1e-5)
    tilted = rotate_tilt(img, 10.0, 0.15)
    assert tilted.shape == img.shape and not torch.allclose(tilted, img, atol=0.05)
    assert tilted.min() >= 0.2 - 1e-5 and tilted.max() <= 0.8 + 1e-5      # only resampled, no border fill


def test_vignette_darkens_corners_not_the_centre():
    img = torch.ones(1, 3, 33, 33)
    out = vignette(img, 0.4)
    assert out[0, 0, 16, 16].item() == pytest.approx(1.0)
    assert out[0, 0, 0, 0].item() == pytest.approx(0.6)


def test_sensor_noise_is_seeded_with_the_given_sigma():
    img = torch.full((1, 3, 64, 64), 0.5)
    a, b = sensor_noise(img, 0.02, seed=1), sensor_noise(img, 0.02, seed=1)
    assert torch.equal(a, b) and not torch.equal(a, sensor_noise(img, 0.02, seed=2))
    assert (a - img).std().item() == pytest.approx(0.02, rel=0.05)


def test_jpeg_loses_a_little_and_more_at_low_quality():
    img = _checker()
    hi, lo = jpeg(img, 95), jpeg(img, 10)
    err_hi, err_lo = (hi - img).abs().mean().item(), (lo - img).abs().mean().item()
    assert 0 < err_hi < err_lo
    with pytest.raises(ParamError, match="quality"):
        jpeg(img, 0)


def test_gamma_moves_mid_tones_only():
    img = torch.tensor([0.0, 0.25, 1.0]).view(1, 1, 1, 3)
    out = gamma(img, 2.0)
    assert out.flatten().tolist() == pytest.approx([0.0, 0.0625, 1.0])
    with pytest.raises(ParamError, match="gamma"):
        gamma(img, 0.0)


def test_relight_moves_the_highlight(brick):
    maps = scaled_maps(brick, 32)
    centred = relight(maps, brick.normal_convention, (0.0, 0.0), 1.0, 0.0)
    moved = relight(maps, brick.normal_convention, (8.0, 0.0), 1.0, 0.0)
    lit = relight(maps, brick.normal_convention, (0.0, 0.0), 1.0, 0.2)
    left, right = moved[..., :16].mean().item(), moved[..., 16:].mean().item()
    assert right > left                                   # the light is to the right (+x)
    assert lit.mean() > centred.mean()                    # ambient adds light


def test_scaled_maps_tile_and_crop(brick):
    full = scaled_maps(brick, 32)["basecolor"]
    half = scaled_maps(brick, 32, 0.5)["basecolor"]
    assert half.shape == full.shape and torch.equal(half[..., :16, :16], half[..., 16:, 16:])
    double = scaled_maps(brick, 32, 2)["basecolor"]
    assert double.shape == full.shape and not torch.allclose(double, full)
    with pytest.raises(ParamError, match="scale"):
        scaled_maps(brick, 32, 3)


def test_photolike_render_is_seeded_and_off_model(brick):
    look = PhotoLook.random(5)
    assert 3.0 <= abs(look.rotation_deg) <= 15.0 and 3.0 <= (look.light_offset[0] ** 2 + look.light_offset[1] ** 2) ** 0.5 <= 8.0
    a, b = photolike_render(brick, 32, look, seed=1), photolike_render(brick, 32, look, seed=1)
    plain = photolike_render(brick, 32, PhotoLook(), seed=1)
    assert a.shape == (1, 3, 32, 32) and torch.equal(a, b)
    assert (a - plain).abs().mean() > 0.01
    turned = photolike_render(brick, 32, PhotoLook(rot90=1), seed=1)
    assert torch.allclose(turned, torch.rot90(plain, 1, dims=(-2, -1)))
