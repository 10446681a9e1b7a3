"""Properties every registered generator must have: range, determinism, tileability, resolution
independence, batching, and clear errors."""

import numpy as np
import pytest

from diffproxy import generators
from diffproxy.errors import ParamError, ResolutionError

EXPECTED = {"brick", "tile_paraboloid", "tile_brick", "stripes", "scratches", "arc_pavement"}
NAMES = sorted(generators.names())


def box_down(img: np.ndarray, k: int) -> np.ndarray:
    h = img.shape[0] // k
    return img.reshape(h, k, h, k).mean(axis=(1, 3))


def test_the_six_paper_generators_are_registered():
    assert EXPECTED <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_render_is_float32_in_unit_range_and_not_flat(name):
    img = generators.get(name).render(None, res=64)
    assert img.dtype == np.float32 and img.shape == (64, 64)
    assert img.min() >= 0.0 and img.max() <= 1.0
    assert img.std() > 0.02


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_for_params_and_seed(name):
    g = generators.get(name)
    p = g.space.sample(1, seed=11)[0]
    np.testing.assert_array_equal(g.render(p, 64, seed=5), g.render(p, 64, seed=5))


@pytest.mark.parametrize("name", NAMES)
def test_tileable_no_seam_on_the_torus(name):
    g = generators.get(name)
    for p in g.space.sample(4, seed=1):
        img = g.render(p, 128).astype(np.float64)
        for a in (img, img.T):
            # On the torus the wrap-around step is just another column step: it may coincide with
            # a joint, but it can be no larger than the largest step inside the image.
            steps = np.abs(np.diff(a, axis=1)).mean(axis=0)
            seam = np.abs(a[:, 0] - a[:, -1]).mean()
            assert seam <= steps.max() + 0.01, (p, seam, steps.max())


@pytest.mark.parametrize("name", NAMES)
def test_resolution_independent(name):
    g = generators.get(name)
    for p in g.space.sample(3, seed=2):
        hi = box_down(g.render(p, 512).astype(np.float64), 4)
        lo = g.render(p, 128).astype(np.float64)
        assert np.abs(hi - lo).mean() < 0.04, p


@pytest.mark.parametrize("name", NAMES)
def test_batch_matches_single(name):
    g = generators.get(name)
    ps = g.space.sample(3, seed=4)
    batch = g.render_batch(ps, 64, seed=1)
    assert batch.shape == (3, 64, 64) and batch.dtype == np.float32
    for b, p in zip(batch, ps):
        np.testing.assert_allclose(b, g.render(p, 64, seed=1), atol=1e-5)


@pytest.mark.parametrize("name", NAMES)
def test_artist_samples_vary(name):
    g = generators.get(name)
    imgs = g.render_batch(g.space.sample(6, seed=9), 64)
    assert np.abs(imgs[1:] - imgs[:1]).mean() > 0.01


@pytest.mark.parametrize("name", NAMES)
def test_bad_input_is_named(name):
    g = generators.get(name)
    with pytest.raises(ParamError, match="unknown parameter 'nonsense'"):
        g.render({"nonsense": 1}, 32)
    first = g.space.specs[0]
    if first.kind in ("int", "float"):
        with pytest.raises(ParamError, match=first.name):
            g.render({first.name: first.high + 1000}, 32)
    for res in (0, -4, 10**6, 3.5):
        with pytest.raises(ResolutionError):
            g.render(None, res)


def test_unknown_generator_lists_known():
    with pytest.raises(ParamError, match="unknown generator 'nope'"):
        generators.get("nope")
