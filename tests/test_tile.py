"""Tile Generator (Paraboloid and Brick): what each parameter does, and that the gather is exact."""

import numpy as np
import pytest

from diffproxy import generators
from diffproxy.errors import ParamError
from diffproxy.generators.tile import tile_layout

TILES = ("tile_paraboloid", "tile_brick")


def cell_maxima(img: np.ndarray, nx: int, ny: int) -> np.ndarray:
    """Maximum around each tile (res divisible by 2·nx and 2·ny): tile (i, j) is centred at
    (i/nx, j/ny), so rolling by half a cell puts each tile in a block of its own."""
    res = img.shape[0]
    img = np.roll(img, (res // (2 * ny), res // (2 * nx)), axis=(0, 1))
    return img.reshape(ny, res // ny, nx, res // nx).max(axis=(1, 3))


def dominant_frequency(profile: np.ndarray) -> int:
    spectrum = np.abs(np.fft.rfft(profile - profile.mean()))
    return int(np.argmax(spectrum))


@pytest.mark.parametrize("name", TILES)
def test_tile_counts_are_the_dominant_frequencies(name):
    g = generators.get(name)
    img = g.render({"x_amount": 5, "y_amount": 7}, 280).astype(np.float64)
    assert dominant_frequency(img.mean(axis=0)) == 5
    assert dominant_frequency(img.mean(axis=1)) == 7


@pytest.mark.parametrize("name", TILES)
def test_random_mask_drops_tiles(name):
    g = generators.get(name)
    params = {"x_amount": 8, "y_amount": 8}
    full = g.render(params, 128)
    masked = g.render({**params, "random_mask": 0.5}, 128)
    peaks = cell_maxima(masked, 8, 8)
    assert masked.mean() < 0.75 * full.mean()
    assert 16 <= (peaks < 0.01).sum() <= 48  # about half of the 64 tiles are gone
    assert ((peaks < 0.01) | (peaks > 0.95)).all()  # the rest are untouched


@pytest.mark.parametrize("name", TILES)
def test_luminance_random_varies_tile_maxima(name):
    g = generators.get(name)
    plain = cell_maxima(g.render({"x_amount": 6, "y_amount": 6}, 120), 6, 6)
    varied = cell_maxima(g.render({"x_amount": 6, "y_amount": 6, "luminance_random": 1.0}, 120), 6, 6)
    assert plain.std() < 1e-3 and plain.min() > 0.95
    assert varied.std() > 0.15 and varied.min() < 0.5


def test_brick_pattern_has_flat_tops_unlike_the_paraboloid():
    params = {"x_amount": 4, "y_amount": 4}
    dome = generators.get("tile_paraboloid").render(params, 128)
    brick = generators.get("tile_brick").render({**params, "pattern_specific": 0.2}, 128)
    assert (brick > 0.98).mean() > 0.5
    assert (dome > 0.98).mean() < 0.05


@pytest.mark.parametrize("name", TILES)
def test_changing_a_count_keeps_the_other_tiles_random_values(name):
    g = generators.get(name)
    params = {"y_amount": 5, "luminance_random": 1.0}
    four = cell_maxima(g.render({**params, "x_amount": 4}, 240), 4, 5)
    six = cell_maxima(g.render({**params, "x_amount": 6}, 240), 6, 5)
    np.testing.assert_allclose(six[:, :4], four, atol=2e-3)
    other_seed = cell_maxima(g.render({**params, "x_amount": 4}, 240, seed=1), 4, 5)
    assert np.abs(other_seed - four).max() > 0.1


def test_position_offset_shifts_each_row_by_that_many_cells():
    g = generators.get("tile_paraboloid")
    img = g.render({"x_amount": 4, "y_amount": 4, "position_offset": 0.5}, 256)
    row1, row2 = img[64], img[128]  # through the centres of tile rows 1 and 2
    np.testing.assert_allclose(row2, np.roll(row1, 32), atol=1e-5)  # half a 64-px cell


def test_hard_edged_bricks_stay_resolution_independent():
    g = generators.get("tile_brick")
    params = {"x_amount": 7, "y_amount": 3, "pattern_specific": 0.0, "rotation_random": 0.05,
              "interstice_x": 0.1, "interstice_y": 0.2}
    hi = g.render(params, 512).astype(np.float64).reshape(128, 4, 128, 4).mean(axis=(1, 3))
    assert np.abs(hi - g.render(params, 128)).mean() < 0.01


def splat_reference(name: str, params: dict, res: int, seed: int = 0) -> np.ndarray:
    """Every tile and its torus copies evaluated at every pixel: slow, but with nothing culled."""
    g = generators.get(name)
    p = g.space.validate(params)
    layout = tile_layout(p, seed)
    ny, nx = layout.shape
    cos, sin = np.cos(layout.angle), np.sin(layout.angle)
    hx, hy = np.maximum(layout.half_x, 1e-9), np.maximum(layout.half_y, 1e-9)
    frame = g.pattern.frame(p, hx, hy, cos, sin, res)
    t = (np.arange(res) + 0.5) / res
    x, y = np.meshgrid(t, t)
    out = np.zeros((res, res))
    for j in range(ny):
        for i in range(nx):
            cx = (i + layout.row_offset[j] + layout.jitter_x[j, i]) / nx
            cy = (j + layout.jitter_y[j, i]) / ny
            sx, sy = (np.broadcast_to(s, (ny, nx))[j, i] for s in (frame.scale_x, frame.scale_y))
            extras = [np.full((res, res), e[j, i]) for e in frame.extras]
            for ox in (-2, -1, 0, 1, 2):
                for oy in (-2, -1, 0, 1, 2):
                    dx, dy = x - cx - ox, y - cy - oy
                    gx = sx * (cos[j, i] * dx + sin[j, i] * dy) / hx[j, i]
                    gy = sy * (-sin[j, i] * dx + cos[j, i] * dy) / hy[j, i]
                    out = np.maximum(out, g.pattern.value(gx, gy, extras) * layout.luminance[j, i])
    return out


@pytest.mark.parametrize("name", TILES)
def test_gather_equals_a_splat_of_every_tile_on_the_torus(name):
    g = generators.get(name)
    for p in g.space.sample(3, seed=7, prior="uniform"):
        p = {**p, "x_amount": min(p["x_amount"], 6), "y_amount": min(p["y_amount"], 6)}
        np.testing.assert_allclose(g.render(p, 40), splat_reference(name, p, 40), atol=1e-4)


def test_bevel_belongs_to_the_brick_pattern_only():
    with pytest.raises(ParamError, match="pattern_specific"):
        generators.get("tile_brick").render({"pattern_specific": 1.5}, 32)
    with pytest.raises(ParamError, match="unknown parameter 'pattern_specific'"):
        generators.get("tile_paraboloid").render({"pattern_specific": 0.2}, 32)
