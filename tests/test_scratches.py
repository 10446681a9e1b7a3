"""Scratches generator: coverage, direction, per-spline stability, ink and placement."""

import numpy as np
import pytest
import torch

from diffproxy import generators
from torch_edge_cases import assert_finite_at_range_ends

STRAIGHT = {"distortion": 0.0, "scale_random": 0.0, "width_random": 0.0, "luminance_random": 0.0}


@pytest.fixture(scope="module")
def scratches():
    return generators.get("scratches")


def structure_tensor(img: np.ndarray) -> np.ndarray:
    """Summed outer product of the image gradient, [[xx, xy], [xy, yy]], from spectral derivatives
    (Parseval: Σ|F(k)|² k kᵀ) inside the Nyquist disc: isotropic, where finite differences and the
    square frequency domain both favour some directions."""
    ky, kx = np.meshgrid(np.fft.fftfreq(img.shape[0]), np.fft.fftfreq(img.shape[1]), indexing="ij")
    power = np.abs(np.fft.fft2(img - img.mean())) ** 2 * (kx * kx + ky * ky <= 0.25)
    return np.array([[np.sum(power * kx * kx), np.sum(power * kx * ky)],
                     [np.sum(power * kx * ky), np.sum(power * ky * ky)]])


def coherence_and_line_angle(img: np.ndarray) -> tuple[float, float]:
    """(λ1 − λ2)/(λ1 + λ2) and the line direction (perpendicular to the dominant gradient), mod π."""
    (xx, xy), (_, yy) = structure_tensor(img.astype(np.float64))
    coherence = np.hypot(xx - yy, 2 * xy) / (xx + yy)
    gradient_angle = 0.5 * np.arctan2(2 * xy, xx - yy)
    return float(coherence), float((gradient_angle + np.pi / 2) % np.pi)


def test_is_registered_as_stochastic(scratches):
    assert scratches.stochastic
    assert scratches.space["spline_number"].low == 1 and scratches.space["spline_number"].high == 512


def test_more_splines_cover_more(scratches):
    coverage = [(scratches.render({"spline_number": n}, 128) > 0.05).mean() for n in (8, 32, 128)]
    assert coverage[0] < coverage[1] < coverage[2]
    assert coverage[0] > 0.0


def test_adding_splines_keeps_the_first_ones(scratches):
    few = scratches.render({"spline_number": 20}, 256)
    more = scratches.render({"spline_number": 60}, 256)
    assert np.all(more >= few - 1e-6)  # max-combine of a superset of the same splines
    assert more.mean() > few.mean() * 1.5
    untouched = more == few
    assert untouched[few > 0].mean() > 0.5  # most of the old splines' pixels are unchanged


@pytest.mark.parametrize("rotation", [0.0, 0.1, 0.3, 0.7])
def test_no_rotation_random_gives_one_direction(scratches, rotation):
    # Wide lines: thin ones alias, and the folded spectrum tilts the estimate by a few degrees.
    img = scratches.render({**STRAIGHT, "width": 2.0, "spline_number": 40, "rotation": rotation,
                            "rotation_random": 0.0}, 256)
    coherence, angle = coherence_and_line_angle(img)
    assert coherence > 0.9
    expected = (2 * np.pi * rotation) % np.pi
    assert min(abs(angle - expected), np.pi - abs(angle - expected)) < 0.05


def test_rotation_random_spreads_the_directions(scratches):
    coherence = [coherence_and_line_angle(scratches.render(
        {**STRAIGHT, "spline_number": 256, "rotation": 0.1, "rotation_random": spread}, 256))[0]
        for spread in (0.0, 0.3, 1.0)]
    assert coherence[0] > coherence[1] > coherence[2]
    assert coherence[2] < 0.15


def test_ink_is_proportional_to_width_and_independent_of_resolution(scratches):
    one = {**STRAIGHT, "spline_number": 1, "scale": 0.5}
    thin = scratches.render({**one, "width": 0.5}, 256).mean()
    thick = scratches.render({**one, "width": 1.0}, 256).mean()
    assert thick / thin == pytest.approx(2.0, rel=0.03)
    for res in (64, 512):
        assert scratches.render({**one, "width": 0.5}, res).mean() == pytest.approx(thin, rel=0.03)


def test_low_position_random_clusters_at_the_centre(scratches):
    params = {"spline_number": 64, "scale": 0.1, "position_random": 0.0}
    img = scratches.render(params, 128)
    assert img[32:96, 32:96].sum() > 0.99 * img.sum()
    spread = scratches.render({**params, "position_random": 1.0}, 128)
    assert spread[32:96, 32:96].sum() < 0.5 * spread.sum()


def test_seed_changes_the_pattern_and_luminance_random_dims_splines(scratches):
    a, b = scratches.render(None, 128, seed=0), scratches.render(None, 128, seed=1)
    assert np.abs(a - b).mean() > 0.005
    wide = {**STRAIGHT, "width": 2.0, "spline_number": 16}
    assert scratches.render(wide, 256).max() == pytest.approx(1.0, abs=0.02)
    dim = scratches.render({**wide, "luminance_random": 1.0}, 256)
    assert dim.mean() < 0.8 * scratches.render(wide, 256).mean()


def test_torch_version_is_finite_at_the_ends_of_every_range(scratches):
    """Zero-length and zero-width lines, one spline of two segments, 512 splines of 256 segments."""
    assert_finite_at_range_ends(scratches, 32)


def test_torch_gradients_agree_with_float64_differences_at_a_tiny_step(scratches):
    """Rotation and placement swing long lines across pixels, so a float32 central difference
    has to be fine to measure the slope; run in float64, one at a step of 1e-7 agrees to 1e-5."""
    p = scratches.space.validate(scratches.space.sample(1, seed=4)[0])
    weights = torch.rand(48, 48, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    for name in ("rotation", "position_random"):
        def loss(v: torch.Tensor, name: str = name) -> torch.Tensor:
            img = scratches.render_torch({**p, name: v}, 48, seed=1, dtype=torch.float64)
            assert img.dtype == torch.float64
            return (img * weights).mean()

        x = torch.tensor(float(p[name]), dtype=torch.float64, requires_grad=True)
        loss(x).backward()
        with torch.no_grad():
            fd = (loss(x + 1e-7) - loss(x - 1e-7)) / 2e-7
        assert abs(fd) > 1e-4, name
        assert x.grad.item() == pytest.approx(fd.item(), rel=1e-5), name
