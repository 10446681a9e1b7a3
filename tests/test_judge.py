"""The photo benchmark's held-out judges, on known cases."""

import math

import pytest
import torch

from diffproxy.errors import ImageError
from diffproxy.graph import load_graph
from diffproxy.graph.examples import EXAMPLES_DIR
from diffproxy.judge import (HeldOutJudge, colour_delta_e, ints_exact, optimised_ints, polar_log_spectrum,
                             polar_spectrum_distance, radial_log_spectrum, spectrum_distance)

GRAPH_DIR = EXAMPLES_DIR


def _stripes(period: int, res: int = 64) -> torch.Tensor:
    x = torch.arange(res, dtype=torch.float32)
    row = 0.5 + 0.4 * torch.sin(2 * math.pi * x / period)
    return row.expand(res, res).expand(1, 3, res, res).clone()


def test_colour_delta_e_is_the_lab_distance_of_flat_colours():
    white, black = torch.ones(1, 3, 8, 8), torch.zeros(1, 3, 8, 8)
    de, std_de = colour_delta_e(white, black)
    assert de.item() == pytest.approx(100.0, abs=1e-3)
    assert std_de.item() == pytest.approx(0.0, abs=1e-2)
    same, _ = colour_delta_e(white, white)
    assert same.item() == pytest.approx(0.0, abs=1e-6)


def test_colour_std_sees_speckle_that_averages_to_grey():
    grey = torch.full((1, 3, 16, 16), 0.5)
    teal, pink = torch.tensor([0.35, 0.6, 0.6]), torch.tensor([0.65, 0.4, 0.4])   # average to the grey
    speckle = torch.where(torch.rand(1, 1, 16, 16, generator=torch.Generator().manual_seed(0)) < 0.5,
                          teal.view(1, 3, 1, 1), pink.view(1, 3, 1, 1))
    de, std_de = colour_delta_e(speckle, grey)
    assert de.item() < 5 < std_de.item()


def test_spectrum_peaks_at_a_stripe_frequency():
    spec = radial_log_spectrum(_stripes(8))
    assert int(spec[0].argmax()) + 1 == 64 // 8         # bin k holds radius k + 1 cycles per image


def test_spectrum_distance_tells_scales_apart():
    a, b = _stripes(8), _stripes(16)
    assert spectrum_distance(a, a).item() == pytest.approx(0.0, abs=1e-9)
    assert spectrum_distance(a, b).item() > 0.5
    assert spectrum_distance(a, _stripes(8).roll(3, dims=-1)).item() < 0.05   # a shift changes no power


def test_spectrum_refuses_mismatched_images():
    with pytest.raises(ImageError, match="spectrum"):
        spectrum_distance(torch.zeros(1, 3, 16, 16), torch.zeros(1, 3, 32, 32))


def test_polar_spectrum_puts_stripes_at_their_band_and_angle():
    spec, filled = polar_log_spectrum(_stripes(8))           # 8 cycles along x: angle 0, band 2·log2(8) = 6
    assert spec.shape == (1, 10, 8) and filled.shape == (10, 8)           # half octaves over [1, 32)
    peak = int(spec[0].masked_fill(~filled, -99).argmax())
    assert divmod(peak, 8) == (6, 0)
    turned = polar_log_spectrum(_stripes(8).transpose(-1, -2))[0]
    assert int(turned[0].masked_fill(~filled, -99).argmax()) == 6 * 8 + 4      # 90°: angle sector 4 of 8


def test_polar_spectrum_band_one_holds_the_diagonal_neighbours_of_dc():
    """(±1, ±1) has r² = 2: band 1 (2 ≤ r² < 4) at 45° and 135°, not band 0 by a rounded √2."""
    _, filled = polar_log_spectrum(_stripes(8))
    assert filled[1].tolist() == [False, False, True, False, False, False, True, False]
    assert filled[0].tolist() == [True, False, False, False, True, False, False, False]


@pytest.mark.parametrize("sign, sector", [(1, 2), (-1, 6)])
def test_polar_spectrum_puts_a_diagonal_stripe_and_its_partner_in_one_sector(sign, sector):
    """A 45° (135°) stripe at (8, ±8) cycles: f and −f share the sector starting at 45° (135°)."""
    x = torch.arange(64, dtype=torch.float32)
    img = (0.5 + 0.4 * torch.sin(2 * math.pi * 8 * (x[None, :] + sign * x[:, None]) / 64)).expand(1, 3, 64, 64)
    spec, _ = polar_log_spectrum(img)
    band = spec[0, 7]                                       # r² = 128 = 2⁷
    assert int(band.argmax()) == sector
    assert band[sector] - band[sector - 1] > 0.4            # the peak is not split with the sector below


def test_polar_spectrum_distance_sees_a_turn_and_a_scale_but_not_a_shift():
    a = _stripes(8)
    assert polar_spectrum_distance(a, a).item() == pytest.approx(0.0, abs=1e-9)
    assert polar_spectrum_distance(a.roll(3, dims=-1), a).item() < 0.05
    assert polar_spectrum_distance(a.transpose(-1, -2), a).item() > 0.5
    assert polar_spectrum_distance(_stripes(16), a).item() > 0.5


def test_polar_spectrum_distance_grows_with_speckle_blended_over_a_pattern():
    """What the radial spectrum missed on the brick targets: more speckle is farther, monotonically."""
    g = torch.Generator().manual_seed(0)
    target = _stripes(8) + 0.03 * torch.randn(1, 1, 64, 64, generator=g)
    other = _stripes(8).roll(2, dims=-1) + 0.03 * torch.randn(1, 1, 64, 64, generator=g)
    noise = 0.5 + 0.2 * torch.randn(1, 1, 64, 64, generator=g).expand(1, 3, 64, 64)
    d = [polar_spectrum_distance(((1 - a) * other + a * noise).clamp(0, 1), target.clamp(0, 1)).item()
         for a in (0.0, 0.25, 0.5, 1.0)]
    assert d == sorted(d) and d[-1] > d[0] + 0.3


def test_polar_spectrum_distance_has_a_gradient():
    g = torch.Generator().manual_seed(1)
    x = (0.2 + 0.6 * torch.rand(1, 3, 8, 8, generator=g, dtype=torch.float64)).requires_grad_()
    target = 0.2 + 0.6 * torch.rand(1, 3, 8, 8, generator=g, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda im: polar_spectrum_distance(im, target), (x,))


def test_polar_spectrum_refuses_mismatched_or_tiny_images():
    with pytest.raises(ImageError, match="polar_spectrum"):
        polar_spectrum_distance(torch.zeros(1, 3, 16, 16), torch.zeros(1, 3, 32, 32))
    with pytest.raises(ImageError, match="polar spectrum judge needs square"):
        polar_log_spectrum(torch.zeros(1, 3, 16, 32))


def test_held_out_judge_ranks_a_similar_texture_closer():
    judge = HeldOutJudge()
    assert judge.name != "vgg19-random-avgpool-seed0"     # not the optimiser's backbone
    a, near, far = _stripes(8), _stripes(8).roll(5, dims=-1), _stripes(32)
    d = judge(torch.cat([a, near, far]), a)
    assert d[0].item() == pytest.approx(0.0, abs=1e-6)
    assert d[1] < d[2]


def test_ints_exact_counts_matching_integers():
    graph = load_graph(GRAPH_DIR / "red_brick.json")
    ints = optimised_ints(graph)
    assert ints, "red_brick optimises integer counts"
    truth = {nid: dict(graph.params(nid)) for nid in graph.generator_nodes()}
    assert ints_exact(graph, truth, truth) == 1.0
    node, name = ints[0]
    found = {nid: dict(values) for nid, values in truth.items()}
    found[node][name] += 1
    assert ints_exact(graph, found, truth) == pytest.approx(1.0 - 1.0 / len(ints))
