"""Stripes: count, skew, width, softness and analytic anti-aliasing."""

import numpy as np
import pytest

from diffproxy import generators


def render(res: int = 256, **params) -> np.ndarray:
    return generators.get("stripes").render(params, res).astype(np.float64)


def spectral_peak(img: np.ndarray) -> tuple[int, int]:
    """(vertical, horizontal) frequency of the strongest non-DC component, signs folded to ky ≥ 0."""
    power = np.abs(np.fft.fft2(img - img.mean()))
    ky, kx = np.unravel_index(np.argmax(power), power.shape)
    res = img.shape[0]
    ky, kx = (ky + res // 2) % res - res // 2, (kx + res // 2) % res - res // 2
    return (int(ky), int(kx)) if ky > 0 or (ky == 0 and kx >= 0) else (int(-ky), int(-kx))


@pytest.mark.parametrize("n", [1, 3, 10, 25, 40])
def test_stripe_count_is_the_dominant_frequency(n):
    img = render(stripes=n, shift=0)
    assert spectral_peak(img) == (n, 0)
    np.testing.assert_allclose(img, np.repeat(img[:, :1], 256, axis=1), atol=1e-6)  # horizontal


@pytest.mark.parametrize("n, shift", [(10, 1), (10, 10), (6, 20)])
def test_shift_skews_by_whole_periods_across_the_width(n, shift):
    # The phase y·N − x·shift is constant along the stripes: peak at (N, −shift).
    assert spectral_peak(render(stripes=n, shift=shift)) == (n, -shift)


@pytest.mark.parametrize("width", [0.1, 0.35, 0.8])
def test_width_is_the_covered_fraction(width):
    img = render(stripes=7, shift=3, width=width, softness=0.0)
    assert img.mean() == pytest.approx(width, abs=0.005)


def test_softness_blurs_edges_and_keeps_the_peak():
    imgs = [render(stripes=8, shift=0, softness=s) for s in (0.0, 0.5, 1.0)]
    edges = [np.abs(np.diff(i[:, 0])).max() for i in imgs]
    grey = [((i > 0.05) & (i < 0.95)).mean() for i in imgs]
    assert edges[0] > edges[1] > edges[2]
    assert grey[0] < grey[1] < grey[2]
    assert min(i.max() for i in imgs) > 0.93  # a pixel-averaged triangle tip at softness 1


def test_stripes_finer_than_a_pixel_average_to_their_mean():
    img = render(res=32, stripes=100, shift=0, width=0.3)
    assert img.std() < 1e-3 and img.mean() == pytest.approx(0.3, abs=1e-3)
