"""Arc Pavement: rows, bricks per arc, per-brick randomness, and the arc-group torus."""

import numpy as np
import pytest

from diffproxy import generators
from diffproxy.errors import ParamError
from diffproxy.generators.arc_pavement import ARC_RADIUS, BORDER_SHIFT, ArcPavement
from torch_edge_cases import assert_finite_at_range_ends

PLAIN = {"pattern_width": 0.8, "pattern_height": 0.7, "pattern_height_decrease": 0.0}


def runs_above_half(profile: np.ndarray, circular: bool) -> int:
    """How many separate stretches of `profile` exceed 0.5 (bricks crossed by a line)."""
    on = profile > 0.5
    starts = on & ~np.roll(on, 1)
    if not circular:
        starts[0] = on[0]
    return int(starts.sum())


def midline_samples(img: np.ndarray, arcs: int, row: int, angles_deg: np.ndarray) -> np.ndarray:
    """Pixel values along the middle of an even row of the first arc column (one arc group).

    That row's arc is the circle of radius ARC_RADIUS about (column centre, (row + ½)/arcs).
    """
    res = img.shape[0]
    phi = np.radians(angles_deg)
    x = 0.25 - BORDER_SHIFT + ARC_RADIUS * np.cos(phi)
    y = (row + 0.5) / arcs + ARC_RADIUS * np.sin(phi)
    return img[(y * res).astype(int) % res, (x * res).astype(int) % res]


def brick_centre_angles(n: int) -> np.ndarray:
    """Angles of the brick centres of an even row with n bricks (the arc runs from 135° to 45°)."""
    return 135.0 - 90.0 * (np.arange(n) + 0.5) / n


@pytest.mark.parametrize("arcs", [6, 11])
def test_arcs_amount_sets_the_number_of_rows(arcs):
    img = generators.get("arc_pavement").render({**PLAIN, "pattern_amount": 8, "arcs_amount": arcs}, 256)
    centre = round((0.25 - BORDER_SHIFT) * 256)
    profile = img[:, centre - 10:centre + 10].max(axis=1)  # wider than a brick: one hit per row
    assert runs_above_half(profile, circular=True) == arcs


@pytest.mark.parametrize("bricks", [5, 9, 14])
def test_pattern_amount_sets_the_bricks_along_an_arc(bricks):
    img = generators.get("arc_pavement").render({**PLAIN, "pattern_amount": bricks, "arcs_amount": 6}, 512)
    along = midline_samples(img, arcs=6, row=2, angles_deg=np.linspace(134.0, 46.0, 600))
    assert runs_above_half(along, circular=False) == bricks


def test_color_random_varies_brick_luminance():
    g = generators.get("arc_pavement")
    params = {**PLAIN, "pattern_amount": 10, "arcs_amount": 6}
    angles = brick_centre_angles(10)
    plain = np.concatenate([midline_samples(g.render(params, 256), 6, r, angles) for r in (0, 2, 4)])
    varied_img = g.render({**params, "color_random": 1.0}, 256)
    varied = np.concatenate([midline_samples(varied_img, 6, r, angles) for r in (0, 2, 4)])
    assert plain.min() > 0.99
    assert varied.std() > 0.15 and len(np.unique(np.round(varied, 3))) > 20


def test_changing_counts_keeps_the_remaining_bricks_random_values():
    g = generators.get("arc_pavement")
    params = {**PLAIN, "color_random": 1.0}

    def lum(n: int, arcs: int) -> np.ndarray:
        img = g.render({**params, "pattern_amount": n, "arcs_amount": arcs}, 512)
        return midline_samples(img, arcs, 2, brick_centre_angles(n))

    np.testing.assert_allclose(lum(9, 6)[:8], lum(8, 6), atol=2e-3)
    np.testing.assert_allclose(lum(8, 7), lum(8, 6), atol=2e-3)


def test_groups_tile_the_torus():
    params = {**PLAIN, "pattern_amount": 7, "arcs_amount": 5}
    one = ArcPavement(groups=1).render(params, 64)
    two = ArcPavement(groups=2).render(params, 128)
    np.testing.assert_allclose(two, np.tile(one, (2, 2)), atol=1e-5)


def test_joint_jitter_moves_joints_but_keeps_the_bricks():
    g = generators.get("arc_pavement")
    params = {**PLAIN, "pattern_amount": 10, "arcs_amount": 6}
    steady = g.render(params, 256)
    jittered = g.render({**params, "global_pattern_width_random": 0.3}, 256)
    assert np.abs(jittered - steady).mean() > 0.02
    assert abs(jittered.mean() - steady.mean()) < 0.01  # random widths without bigger gaps


def test_zero_rows_are_rejected_by_name():
    with pytest.raises(ParamError, match="arcs_amount"):
        generators.get("arc_pavement").render({"arcs_amount": 0}, 32)


def test_torch_version_is_finite_at_the_ends_of_every_range():
    """Zero-width and zero-height bricks, one brick per arc and one row, and the maximum counts."""
    assert_finite_at_range_ends(generators.get("arc_pavement"), 32)
