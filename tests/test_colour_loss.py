"""The optimiser's colour term: its value on known images, its gradient, and weight 0 = the old loss."""

import dataclasses

import pytest
import torch

from diffproxy.graph import load_graph
from diffproxy.graph.examples import EXAMPLES_DIR
from diffproxy.optimize import get_preset
from diffproxy.optimize.losses import LAB_SCALE, colour_distance
from diffproxy.optimize.problem import Problem
from diffproxy.perceptual import build_fallback
from diffproxy.colour import lab_moments

from graph_standins import standin_loader

GRAPH_DIR = EXAMPLES_DIR


def _flat(value: float, res: int = 8) -> torch.Tensor:
    return torch.full((1, 3, res, res), value)


def test_value_on_flat_images():
    mean, std = lab_moments(_flat(0.0))
    # white against black: |ΔL| = 100 in the mean, no difference in spread
    assert colour_distance(_flat(1.0), mean, std).item() == pytest.approx(100.0 / LAB_SCALE, abs=1e-3)
    assert colour_distance(_flat(0.0), mean, std).item() == pytest.approx(0.0, abs=1e-6)


def test_it_sees_spread_that_the_mean_hides():
    grey = _flat(0.5, 16)
    halves = torch.cat([_flat(0.3, 16)[..., :8, :], _flat(0.7, 16)[..., 8:, :]], dim=2)
    mean, std = lab_moments(grey)
    d = colour_distance(halves, mean, std).item()
    hm, hs = lab_moments(halves)
    assert d == pytest.approx(((hm - mean).abs().sum() + (hs - std).abs().sum()).item() / LAB_SCALE, rel=1e-5)
    assert (hs - std).abs().sum() > 5 * (hm - mean).abs().sum()       # mostly the spread


def test_gradient_flows_to_the_render():
    target = torch.rand(1, 3, 8, 8, generator=torch.Generator().manual_seed(0))
    mean, std = lab_moments(target)
    x = torch.full((2, 3, 8, 8), 0.4, requires_grad=True)
    colour_distance(x, mean, std).sum().backward()
    assert torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0


@pytest.fixture(scope="module")
def problems():
    """One graph and target, scored with colour weight 0 and 2 (a cheap Gabor backbone, stand-in proxies)."""
    graph = load_graph(GRAPH_DIR / "red_brick.json")
    target = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    preset = dataclasses.replace(get_preset("quick"), res=32, scales=(32,))
    backbone = build_fallback("gabor-pyramid")
    return [Problem(graph, target, dataclasses.replace(preset, colour_weight=w), backbone,
                    proxy_loader=standin_loader(32)) for w in (0.0, 2.0)]


def test_weight_zero_is_the_old_loss_exactly(problems):
    off, on = problems
    theta = off.evaluator.parameters()
    g, s = off.global_loss(theta), off.style_loss(theta)
    assert torch.equal(g["total"], g["feature"] + off.preset.style_weight * g["style"])
    assert torch.equal(s["total"], s["style"])
    g2, s2 = on.global_loss(on.evaluator.parameters()), on.style_loss(on.evaluator.parameters())
    assert g2["colour"] > 0
    assert g2["total"].item() == pytest.approx((g["total"] + 2.0 * g["colour"]).item(), rel=1e-5)
    assert s2["total"].item() == pytest.approx((s["style"] + 2.0 * s["colour"]).item(), rel=1e-5)
