"""The PPTBF generator: quantile coverage, the 18 tilings, lattice snapping, windows, masks, batching."""

import math

import numpy as np
import pytest
import torch
from scipy import ndimage

from diffproxy import generators
from diffproxy.errors import ParamError
from diffproxy.generators import pptbf
from diffproxy.generators.pptbf import cells as cells_module
from diffproxy.generators.pptbf import window
from diffproxy.generators.pptbf.cells import build_cells
from diffproxy.generators.pptbf.pattern import NEAREST_POINTS
from diffproxy.generators.pptbf.threshold import coverage_cut, coverage_mask
from diffproxy.generators.pptbf.tilings import PAVEMENT_CASES, TILINGS, pavement_tiles
from diffproxy.generators.pptbf.window import border_radii, start_angles

GEN = generators.get("pptbf")
# cells made visible: window only, cellular, points at the cell centres, a blob per cell
CELLS = dict(feature_mixture=0, window_blend=1.0, jitter=0.0, window_larp=0.0, window_smoothness=0.0,
             threshold=0.3, distortion_amplitude=0.0)


def periodic_components(mask: np.ndarray) -> int:
    """Connected components of a mask on the torus (4-connectivity), merging across the borders."""
    labels, n = ndimage.label(mask)
    parent = list(range(n + 1))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in ((labels[:, 0], labels[:, -1]), (labels[0], labels[-1])):
        for i, j in zip(a, b):
            if i and j:
                parent[find(i)] = find(j)
    return len({find(i) for i in range(1, n + 1)})


def test_registered_with_window_shape_and_mixture_fixed_for_the_proxy():
    assert isinstance(GEN, pptbf.PPTBFGenerator)
    for name in ("window_shape", "feature_mixture"):
        spec = GEN.space[name]
        assert spec.kind == "choice" and spec.is_fixed and spec.artist_low == 1
    assert len(TILINGS) == 18


@pytest.mark.parametrize("threshold", [0.15, 0.5, 0.85])
def test_threshold_sets_the_foreground_fraction(threshold):
    for p in GEN.space.sample(3, seed=5):
        mask = GEN.render({**p, "threshold": threshold}, 64)
        assert abs((mask > 0.5).mean() - threshold) < 0.03, p
        assert abs(mask.mean() - threshold) < 0.03, p


def test_antialiased_mask_is_the_binary_mask_plus_contour_coverage():
    p = GEN.space.sample(1, seed=3)[0]
    hard = pptbf.pptbf_mask(p, 80, antialias=False)
    soft = pptbf.pptbf_mask(p, 80)
    assert hard.dtype == torch.float32 and set(hard.unique().tolist()) <= {0.0, 1.0}
    assert torch.equal(soft > 0.5, hard > 0.5)
    fractional = ((soft > 0) & (soft < 1)).float().mean()
    assert 0.0 < fractional < 0.3


def test_field_is_a_soft_target_whose_coverage_cut_is_the_mask():
    p = GEN.space.sample(1, seed=8)[0]
    field = pptbf.pptbf_field(p, 64)
    assert field.shape == (64, 64) and 0.0 <= field.min() and field.max() <= 1.0 and field.std() > 0.05
    raw, mask = pptbf.raw_field(p, 64), pptbf.pptbf_mask(p, 64)
    assert torch.equal(raw > coverage_cut(raw, p["threshold"]), mask > 0.5)
    assert abs(mask.mean().item() - p["threshold"]) < 1e-4  # the anti-aliased mask covers exactly that
    quantile = field.flatten().kthvalue(round((1 - p["threshold"]) * 64 * 64)).values
    contour = ((mask > 0) & (mask < 1)).float().mean()
    assert 0 < ((field > quantile) != (mask > 0.5)).float().mean() <= contour / 2


def test_coverage_cut_gradient_keeps_the_coverage():
    """The cut moves with the contour (a uniform shift of the field moves it as much), a higher
    threshold lowers it, and the ends of the range cover nothing and everything."""
    field = pptbf.raw_field(GEN.space.sample(1, seed=2)[0], 48).requires_grad_(True)
    threshold = torch.tensor(0.4, requires_grad=True)
    cut = coverage_cut(field, threshold)
    cut.backward()
    assert field.grad.sum().item() == pytest.approx(1.0, abs=1e-4)  # a uniform shift moves it as much
    assert threshold.grad.item() < 0
    for t, covered in ((0.0, 0.0), (1.0, 1.0)):
        f = field.detach()
        assert coverage_mask(f, coverage_cut(f, t)).mean().item() == pytest.approx(covered, abs=1e-6)


@pytest.mark.parametrize("index", range(len(TILINGS)))
def test_every_tiling_renders_cells_and_a_non_degenerate_mask(index):
    cells = GEN.render({**CELLS, "tiling": index, "zoom": 5}, 64) > 0.5
    assert periodic_components(cells) >= 4, TILINGS[index].base.name
    mask = GEN.render({"tiling": index, "zoom": 5}, 64)
    assert 0.2 < (mask > 0.5).mean() < 0.8 and mask.std() > 0.3
    assert np.abs(mask - GEN.render({"tiling": index, "zoom": 5}, 64, seed=1)).mean() > 0.05


@pytest.mark.parametrize("zoom, aspect", [(3, 1.0), (5, 1.0), (8, 1.0), (8, 2.0)])
def test_cell_count_follows_zoom_and_aspect(zoom, aspect):
    mask = GEN.render({**CELLS, "tiling": 0, "zoom": zoom, "aspect": aspect}, 96) > 0.5
    assert periodic_components(mask) == round(zoom) * round(zoom / aspect)


@pytest.mark.parametrize("index", [0, 4, 5, 6, 8, 10, 12, 14])
def test_every_tiling_has_zoom_squared_cells(index):
    """zoom counts cells across the image whatever the tiling's cell size (up to the lattice snap)."""
    p = {**CELLS, "tiling": index, "zoom": 6}
    expected = abs(np.linalg.det(pptbf.image_lattice(p))) * TILINGS[index].density
    assert periodic_components(GEN.render(p, 128) > 0.5) == round(expected)
    assert 0.6 * 36 <= expected <= 1.6 * 36


@pytest.mark.parametrize("index", range(len(TILINGS)))
def test_lattice_is_whole_periods_of_the_tiling(index):
    period = TILINGS[index].base.period
    for zoom, rotation, aspect in ((1.7, 0.0, 1.0), (6.3, 0.1, 1.7), (12.8, 0.125, 3.0), (4.0, 1.3, 0.5)):
        m = pptbf.image_lattice({"tiling": index, "zoom": zoom, "rotation": rotation, "aspect": aspect})
        k = np.linalg.solve(period, m)
        assert np.allclose(k, np.round(k), atol=1e-9) and abs(np.linalg.det(k)) >= 1


def test_snapped_lattice_keeps_zoom_rotation_and_aspect_when_there_is_room():
    m = pptbf.image_lattice({"tiling": 0, "zoom": 12, "rotation": 0.1, "aspect": 1.5})
    column_y = m[:, 1]  # the image's y axis: zoom cells along a direction rotated by −α
    assert abs(np.hypot(*column_y) - 12) < 0.6
    assert abs(np.arctan2(column_y[0], column_y[1]) - 0.1 * np.pi) < 0.06
    assert abs(np.hypot(*m[:, 0]) - 8) < 0.6


@pytest.mark.parametrize("index", range(len(TILINGS)))
def test_lattice_field_has_the_image_periods(index):
    """The field one image period away (a column of M) is the same: every tiling tiles, rotated too."""
    p = pptbf.Settings.of({"tiling": index, "zoom": 6, "rotation": 0.1, "aspect": 1.4})
    pattern = pptbf.PPTBFPattern(p, seed=2)
    m = torch.as_tensor(pattern.lattice, dtype=torch.float32)
    u = torch.rand(500, 2, generator=torch.Generator().manual_seed(index))
    u[:, 0] = 0.1 * u[:, 0] - 0.05  # straddle the image border
    for axis in range(2):
        x = u.roll(axis, 1) @ m.T + torch.as_tensor(pattern.offset, dtype=torch.float32)
        shifted = pattern.at_lattice(x + m[:, axis])
        assert (pattern.at_lattice(x) - shifted).abs().max() < 1e-3


def test_rendered_mask_has_no_seam_when_rotated_stretched_and_distorted():
    p = {"tiling": 7, "zoom": 6, "rotation": 0.1, "aspect": 1.4, "distortion_amplitude": 0.05,
         "distortion_gain": 0.5, "distortion_frequency": 1.5}
    img = GEN.render(p, 128).astype(np.float64)
    for a in (img, img.T):
        interior = np.abs(np.diff(a, axis=1)).mean()
        assert np.abs(a[:, 0] - a[:, -1]).mean() <= 2 * interior + 0.02


def test_closed_form_border_matches_the_marching_search():
    """Voronoi borders in closed form (larp 0, L2) equal the general search run on the same cells."""
    tiling = TILINGS[0]
    cells = build_cells(tiling, np.diag([5.0, 5.0]), np.zeros(2), seed=3, jitter=0.8, device=torch.device("cpu"))
    angle0 = start_angles(cells)
    closed = border_radii(cells, tiling, angle0, 4.0, 0.0, 2.0)
    searched = border_radii(cells, tiling, angle0, 4.0, 1e-9, 2.0)
    inner = cells.inner
    assert closed[inner].min() > 0.05
    assert (closed[inner] - searched[inner]).abs().max() < 5e-3


@pytest.mark.parametrize("tiling, seed, jitter, larp, norm, arity, focus", [
    (2, 7, 0.5, 0.8, 2.7, 4.0, [40, 41, 42]), (15, 12, 0.9, 0.9, 1.5, 6.0, [896, 2272, 2880]),
    (15, 11, 1.0, 0.9, 1.5, 6.0, [1614, 2222, 2990]), (15, 12, 0.85, 0.9, 1.0, 8.0, [896, 2272, 2880])])
def test_marched_border_is_where_the_cell_stops_being_nearest(tiling, seed, jitter, larp, norm, arity, focus):
    """Just inside each marched vertex radius the cell's point is the nearest of every cell in the
    table under the cell distance, just outside it is not (tiling 15's cases: a neighbour nearest only
    inside the marched step, which a bisection against the few nearest at the step's ends missed)."""
    table = build_cells(TILINGS[tiling], np.diag([4.0, 4.0]), np.zeros(2), seed=seed, jitter=jitter,
                        device=torch.device("cpu"))
    rows = torch.tensor(focus)[table.inner[focus]]
    angle0 = start_angles(table)
    radii = border_radii(table, TILINGS[tiling], angle0, arity, larp, norm, rows)[rows]
    angle = angle0[rows][:, None] + 2 * math.pi / radii.shape[1] * torch.arange(radii.shape[1])
    ray = torch.stack([torch.cos(angle), torch.sin(angle)], -1)
    rooms = window.border_rooms(table.point, table.centre, table.half).unbind(-1)
    reach = 2.0 * table.half[rows].sum(-1)[:, None]
    for shift, own_nearest in ((-1.2e-3, True), (1.2e-3, False)):
        x = table.point[rows][:, None] + (radii + shift)[..., None] * ray  # (C, V, 2)
        d = window.cell_distance(x[..., 0, None] - table.point[:, 0], x[..., 1, None] - table.point[:, 1],
                                 rooms, larp, norm)[0]  # (C, V, N)
        nearest = d.argmin(-1) == rows[:, None]
        assert bool((nearest == own_nearest)[radii < reach - 1e-3].all())


def test_window_smoothness_cuts_then_rounds_the_polygon_corners():
    """Chamfering (1) cuts each corner at the edge midpoints; rounding (2) bulges back out between them."""
    base = {**CELLS, "window_arity": 2.0, "jitter": 0.6}
    cells = [(pptbf.raw_field({**base, "window_smoothness": s}, 64) > 1e-3).float().mean() for s in (0.0, 1.0, 2.0)]
    assert cells[0] > cells[2] > cells[1]


@pytest.mark.parametrize("mixture", range(5))
@pytest.mark.parametrize("shape", range(4))
def test_every_mixture_and_window_shape_renders(mixture, shape):
    p = {"feature_mixture": mixture, "window_shape": shape, "frequency": 2, "threshold": 0.4}
    field = pptbf.raw_field(p, 48)
    assert torch.isfinite(field).all()
    assert abs((GEN.render(p, 48) > 0.5).mean() - 0.4) < 0.03


def test_deterministic_and_seeded():
    p = GEN.space.sample(1, seed=21)[0]
    a = GEN.render(p, 64, seed=4)
    np.testing.assert_array_equal(a, GEN.render(p, 64, seed=4))
    assert np.abs(a - GEN.render(p, 64, seed=5)).mean() > 0.05


def test_batch_equals_single_across_tilings_and_mixtures():
    ps = [{**p, "feature_mixture": i % 5} for i, p in enumerate(GEN.space.sample(5, seed=13))]
    batch = GEN.render_batch(ps, 48, seed=2)
    assert batch.shape == (5, 48, 48) and batch.dtype == np.float32
    for b, p in zip(batch, ps):
        np.testing.assert_array_equal(b, GEN.render(p, 48, seed=2))


def test_runs_on_cpu_as_torch():
    masks = pptbf.pptbf_masks(GEN.space.sample(2, seed=1), 32, device="cpu")
    assert masks.shape == (2, 32, 32) and masks.device.type == "cpu" and masks.dtype == torch.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    for p in GEN.space.sample(3, seed=17):
        cpu = pptbf.pptbf_mask(p, 64, device="cpu", antialias=False)
        gpu = pptbf.pptbf_mask(p, 64, device="cuda", antialias=False).cpu()
        assert (cpu != gpu).float().mean() < 0.002


def test_too_many_cells_names_zoom_and_aspect():
    with pytest.raises(ParamError, match="zoom"):
        GEN.render({"zoom": 64.0, "aspect": 0.05}, 32)


@pytest.mark.parametrize("name", sorted(pptbf.SEMIPROCTEX_EXAMPLES))
def test_fitted_semiproctex_structures_load_and_render(name):
    threshold, values = pptbf.SEMIPROCTEX_EXAMPLES[name]
    p = pptbf.from_semiproctex(threshold, values)
    assert p["tiling"] == int(values[0]) and p["threshold"] == threshold
    mask = GEN.render(p, 64)
    assert abs((mask > 0.5).mean() - threshold) < 0.03 and mask.std() > 0.2


def test_semiproctex_zoom_keeps_blocks_per_image():
    p = pptbf.from_semiproctex(0.5, pptbf.SEMIPROCTEX_EXAMPLES["bricks"][1])
    assert abs(p["zoom"] - 400 / 92) < 1e-9  # irregular-X: one cell per block
    with pytest.raises(ParamError, match="28 values"):
        pptbf.from_semiproctex(0.5, [1.0, 2.0])


def test_pavement_cases_partition_the_block():
    for case in PAVEMENT_CASES:
        tiles = pavement_tiles(case)
        assert (tiles[:, 2] * tiles[:, 3]).sum() == 16 and len(tiles) <= 8
    with pytest.raises(ValueError, match="not a rectangle"):
        pavement_tiles(("AABA", "CCCC", "DDDD", "EEEE"))


def brute_force_pairs(pattern: pptbf.PPTBFPattern, x: torch.Tensor) -> set[tuple[int, int, float]]:
    """(pixel, table row, window-norm distance) of the windowed pairs by the definition: every
    candidate's distances, the `NEAREST_POINTS` nearest by a full sort, and of those the nearest and
    the ones within the radial footprint."""
    s, cells = pattern.settings, pattern.cells
    rows = cells.neighbours(x, pattern.tiling)
    diff = x[:, None] - cells.point[rows]
    ahead = (cells.centre + cells.half - cells.point).clamp(min=1e-6)[rows]
    behind = (cells.point - cells.centre + cells.half).clamp(min=1e-6)[rows]
    norm = window.blend_norm(diff[..., 0], diff[..., 1], s.window_norm)
    e = (diff.abs() / torch.where(diff >= 0, ahead, behind)).amax(-1)
    dist = (1 - s.window_larp) * norm + s.window_larp * e
    order = dist.argsort(1)[:, :NEAREST_POINTS]
    pairs = set()
    for pixel, columns in enumerate(order.tolist()):
        for rank, column in enumerate(columns):
            if rank == 0 or norm[pixel, column] <= pattern.footprint:
                pairs.add((pixel, int(rows[pixel, column]), round(float(norm[pixel, column]), 5)))
    return pairs


@pytest.mark.parametrize("params", [
    dict(tiling=17, zoom=3.5, jitter=0.8, window_larp=0.3, window_norm=2.5),  # 288 candidates, crowded
    dict(tiling=17, zoom=2.0, jitter=1.0, window_larp=0.9, window_norm=0.6),
    dict(tiling=13, zoom=7.0, jitter=1.0, window_larp=0.0, window_norm=1.0),
    dict(tiling=2, zoom=4.0, jitter=1.0, window_larp=0.7, window_norm=3.0),
    dict(tiling=9, zoom=5.0, jitter=0.5, window_larp=0.5, window_norm=1.5),
])
def test_window_pairs_are_the_weighted_ones_among_the_nearest(params):
    """The first pass keeps exactly the pairs a window can weight among the 18 nearest points (no
    sort for most pixels, `PPTBFPattern.window_pairs`): the same set as sorting every candidate."""
    pattern = pptbf.PPTBFPattern(pptbf.Settings.of(params), seed=5)
    u = torch.rand(400, 2, generator=torch.Generator().manual_seed(1))
    x = u @ torch.as_tensor(pattern.lattice.T, dtype=torch.float32) + torch.as_tensor(pattern.offset,
                                                                                         dtype=torch.float32)
    found = pattern.window_pairs(x)
    got = {(p, r, round(d, 5)) for p, r, d in zip(found.pixel.tolist(), found.row.tolist(), found.radius.tolist())}
    assert got == brute_force_pairs(pattern, x)
    assert found.first.sum() == len(x) and (found.row[found.first] == found.nearest[found.pixel[found.first]]).all()
    assert found.pixel.dtype == found.row.dtype == found.nearest.dtype == torch.int32  # held for a whole image
    if params["tiling"] == 17 and params["zoom"] == 3.5:  # the case that needs the 18th distance
        within = sum(1 for p, r, d in brute_force_pairs(pattern, x) if d <= pattern.footprint)
        rows = pattern.cells.neighbours(x, pattern.tiling)
        everything = (window.blend_norm(*(x[:, None] - pattern.cells.point[rows]).unbind(-1), 2.5)
                      <= pattern.footprint).sum()
        assert everything > within  # some points within the footprint are beyond the 18 nearest


@pytest.mark.parametrize("index", [11, 13, 17])
def test_compacted_cell_table_keeps_every_cell(index, monkeypatch):
    """Blocks cut to their occupied slots (`cells.occupied_first`) hold the same cells, with the same
    points, and give the same field as the full table: only empty slots go."""
    settings = pptbf.Settings.of({"tiling": index, "zoom": 5, "jitter": 0.7, "window_larp": 0.4})
    compact = pptbf.PPTBFPattern(settings, seed=3)
    monkeypatch.setattr(cells_module, "occupied_first", lambda table: table)
    full = pptbf.PPTBFPattern(settings, seed=3)
    assert compact.cells.grid.slots < full.cells.grid.slots

    def occupied(table):
        real = table.point[:, 0] < cells_module.FAR / 2
        return sorted(zip(map(tuple, table.key[real.numpy()].tolist()), table.point[real].tolist()))

    assert occupied(compact.cells) == occupied(full.cells)
    u = torch.rand(300, 2, generator=torch.Generator().manual_seed(index))
    x = u @ torch.as_tensor(full.lattice.T, dtype=torch.float32) + torch.as_tensor(full.offset, dtype=torch.float32)
    assert (compact.at_lattice(x) - full.at_lattice(x)).abs().max() < 1e-5
