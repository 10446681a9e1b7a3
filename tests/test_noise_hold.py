"""Holding the nodes a noise source feeds in Stage II (through the proxies), free elsewhere; the
prior that pulls them towards the graph's values in every gradient stage."""

import dataclasses

import numpy as np
import pytest
import torch
from PIL import Image

from diffproxy.errors import DiffproxyError
from diffproxy.graph import GraphParameters, load_graph
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.noise_hold import NoisePrior, hold_gradients, noise_fed_nodes
from diffproxy.optimize.problem import Problem
from graph_standins import standin_loader

TINY = dataclasses.replace(get_preset("quick"), res=32, scales=(32,), stage1_steps=4, stage2_steps=4,
                           stage3_steps=4, init_samples=2, init_batch=3, placement_repeats=(),
                           polish_radius=0, lr_filters=0.02)


@pytest.fixture(scope="module")
def target_png(tmp_path_factory, backbone):
    """red_brick with more bricks and its speckle turned up: every stage has a reason to move."""
    g = load_graph("red_brick")
    g.set_params("bricks", {"bricks_x": 6, "bricks_y": 16})
    g.set_params("height", {"opacity": 0.3})
    with torch.no_grad():
        render = Problem(g, torch.zeros(1, 3, 32, 32), TINY, backbone).render()[0]
    path = tmp_path_factory.mktemp("target") / "target.png"
    Image.fromarray((render.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)).save(path)
    return path


def test_noise_fed_nodes_are_the_blends_a_noise_source_feeds():
    g = load_graph("red_brick")
    nodes = noise_fed_nodes(g)
    assert {"tone", "height"} <= set(nodes)          # the white-noise `speckle` feeds both
    assert "bricks" not in nodes and "speckle" not in nodes
    for nid in nodes:
        assert any(g.nodes[src].type in ("white_noise", "clouds", "perlin") or not g.nodes[src].inputs
                   for src in g.nodes[nid].inputs.values() if src in g.nodes)


def test_hold_zeroes_only_the_held_nodes_gradient_columns():
    theta = GraphParameters(load_graph("red_brick"))
    held = [j for j, r in enumerate(theta.refs_f) if r.node == "height"]
    assert held
    theta.theta_f.grad = torch.ones_like(theta.theta_f)
    hold_gradients(theta, ["height"])()
    assert (theta.theta_f.grad[held] == 0).all()
    assert int((theta.theta_f.grad != 0).sum()) == theta.theta_f.numel() - len(held)
    assert hold_gradients(theta, ["no_such_node"]) is None


def _moved(a, b, nodes):
    """The noise-fed parameters whose value differs between two stage graphs."""
    return {(n, k) for n in nodes for k, v in a.params(n).items() if isinstance(v, float) and v != b.params(n)[k]}


@pytest.mark.parametrize("hold", [True, False])
def test_stage2_holds_noise_fed_nodes_and_stages_1_and_3_move_them(tmp_path, target_png, backbone, hold):
    out = tmp_path / "run"
    run("red_brick", target_png, preset=dataclasses.replace(TINY, hold_noise_in_proxy_stages=hold),
        method="ours_polish", out_dir=out, backbone=backbone, proxy_loader=standin_loader(32), progress=False)
    initial = load_graph(out / "initial_graph.json")
    stage = {s: load_graph(out / "stages" / f"{s}.json") for s in ("stage1", "stage2", "stage3")}
    nodes = noise_fed_nodes(initial)
    assert _moved(initial, stage["stage1"], nodes)       # free through the real generators
    assert _moved(stage["stage2"], stage["stage3"], nodes)
    assert bool(_moved(stage["stage1"], stage["stage2"], nodes)) is not hold
    others = [n for n in initial.order if n not in nodes]
    assert _moved(stage["stage1"], stage["stage2"], others)   # the rest of Stage II moves either way


def test_noise_prior_is_the_weighted_squared_distance_of_the_noise_fed_parameters_alone():
    g = load_graph("red_brick")
    nodes = noise_fed_nodes(g)
    theta = GraphParameters(g)
    prior = NoisePrior(theta, nodes, weight=0.5)
    assert float(prior(theta).detach()) == 0.0
    fed = next(j for j, r in enumerate(theta.refs_f) if r.node == "height")
    other = next(j for j, r in enumerate(theta.refs_f) if r.node not in nodes)
    moved = theta.theta_f.detach().clone()
    moved[fed] += 0.2
    moved[other] += 0.3                                  # not noise-fed: costs nothing
    batch = torch.stack([theta.theta_f.detach(), moved])
    assert prior(theta.replace(theta_f=batch)).tolist() == pytest.approx([0.0, 0.5 * 0.2 ** 2])
    x = moved.double().requires_grad_(True)
    prior(theta.replace(theta_f=x)).backward()
    expected = torch.zeros_like(x)
    expected[fed] = 2 * 0.5 * 0.2                         # d/dx w·(x − x₀)²
    torch.testing.assert_close(x.grad, expected)


def test_the_noise_prior_is_part_of_every_gradient_stage_objective(backbone):
    g = load_graph("red_brick")
    problem = Problem(g, torch.rand(1, 3, 32, 32), dataclasses.replace(TINY, noise_prior_weight=2.0), backbone)
    theta = problem.evaluator.parameters()
    height = [j for j, r in enumerate(theta.refs_f) if r.node == "height"]
    with torch.no_grad():
        theta.theta_f[height] += 0.1
    for losses in (problem.style_loss(theta), problem.global_loss(theta)):
        assert float(losses["noise_prior"].detach()) == pytest.approx(2.0 * 0.01 * len(height), rel=1e-4)
    style = problem.style_loss(theta)
    assert float(style["total"].detach()) == pytest.approx(float((style["style"] + style["noise_prior"]).detach()), rel=1e-5)
    assert "noise_prior" not in Problem(g, torch.rand(1, 3, 32, 32), TINY, backbone).style_loss(theta)
    with pytest.raises(DiffproxyError, match="noise prior weight must be a finite number ≥ 0, not -1"):
        dataclasses.replace(TINY, noise_prior_weight=-1)
