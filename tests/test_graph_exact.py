"""The evaluator's exact generator mode: the real generator's image, differentiable in the node's
continuous parameters through the graph's filters, batched over θ, with clear errors."""

import copy

import pytest
import torch

from diffproxy.errors import GraphError, ResolutionError
from diffproxy.graph import Evaluator, graph_from_json
from graph_standins import assert_batch_matches_singles

RES = 64


def doc(mode: str = "exact") -> dict:
    """Stripes through a levels and a blend into every map, with the filters away from their clamps."""
    return {
        "resolution": RES,
        "nodes": {
            "planks": {"type": "stripes", "mode": mode, "optimize": True,
                       "params": {"stripes": 6, "width": 0.7, "softness": 0.3, "shift": 2}},
            "grain": {"type": "clouds", "params": {"scale": 4, "seed": 3}},
            "shade": {"type": "levels", "inputs": {"input": "planks"}, "optimize": True,
                      "params": {"in_low": 0.05, "in_high": 0.95, "out_low": 0.1, "out_high": 0.9}},
            "dirty": {"type": "blend", "inputs": {"foreground": "grain", "background": "shade"},
                      "params": {"mode": "multiply", "opacity": 0.6}, "optimize": True},
            "bumps": {"type": "normal", "inputs": {"input": "dirty"}, "params": {"intensity": 2.0}, "optimize": True},
        },
        "outputs": {"basecolor": "dirty", "normal": "bumps", "roughness": "shade", "height": "dirty"},
    }


def loss_of(maps) -> torch.Tensor:
    w = torch.linspace(0.5, 1.5, RES, dtype=torch.float64)
    return sum((m.double() * w).square().mean() for m in maps.values())


def test_exact_mode_gives_the_real_mode_maps():
    g = graph_from_json(doc("real"))
    ev = Evaluator(g)
    with torch.no_grad():
        real = ev.maps(res=256)
        g.set_mode("planks", "exact")
        exact = ev.maps(res=256)
    for name in real:
        assert (real[name] - exact[name]).abs().max() <= 1e-3, name


def test_exact_nodes_continuous_parameters_are_optimised_and_counts_stay_discrete():
    ev = Evaluator(graph_from_json(doc()))
    theta = ev.parameters()
    names = [r.name for r in theta.refs_g]
    assert names == ["stripes", "width", "softness", "shift"]
    loss_of(ev.maps(theta)).backward()
    grad = dict(zip(names, theta.theta_g.grad.tolist()))
    assert grad["width"] != 0.0 and grad["softness"] != 0.0
    assert grad["stripes"] == 0.0 and grad["shift"] == 0.0
    assert theta.theta_f.grad.abs().sum() > 0


def test_gradient_through_the_graph_matches_central_differences():
    ev = Evaluator(graph_from_json(doc()))
    theta = ev.parameters()
    j = [r.name for r in theta.refs_g].index("width")
    loss_of(ev.maps(theta)).backward()
    analytic = float(theta.theta_g.grad[j])
    h = 1e-2
    with torch.no_grad():
        values = []
        for sign in (1.0, -1.0):
            moved = theta.theta_g.detach().clone()
            moved[j] += sign * h
            values.append(float(loss_of(ev.maps(theta.replace(theta_g=moved)))))
    numeric = (values[0] - values[1]) / (2 * h)
    assert analytic == pytest.approx(numeric, rel=0.02)


def test_batched_theta_with_mixed_counts_matches_one_set_at_a_time():
    ev = Evaluator(graph_from_json(doc()))
    theta = ev.parameters()
    draws = theta.sample_g(4, seed=2)
    assert len({(round(float(d[0]), 3), round(float(d[3]), 3)) for d in draws}) > 1   # mixed counts
    batched = assert_batch_matches_singles(ev, theta, draws)
    assert batched["basecolor"].shape == (4, 3, RES, RES)


def test_a_generator_without_an_exact_version_is_refused_by_name(monkeypatch):
    from diffproxy.generators.brick import BrickGenerator

    monkeypatch.setattr(BrickGenerator, "has_torch", property(lambda self: False))   # a black-box generator
    d = doc()
    d["nodes"]["planks"] = {"type": "brick", "mode": "exact"}
    with pytest.raises(GraphError, match=r"node 'planks', field 'mode': generator 'brick' has no exact"):
        graph_from_json(d)
    d["nodes"]["planks"]["mode"] = "real"
    g = graph_from_json(d)
    with pytest.raises(GraphError, match=r"node 'planks': generator 'brick' has no exact"):
        g.set_mode("planks", "exact")
    assert g.mode("planks") == "real"
    with pytest.raises(GraphError, match=r"mode must be one of real, proxy, exact"):
        g.set_mode("planks", "analytic")


def test_out_of_range_theta_names_the_node_and_parameter():
    ev = Evaluator(graph_from_json(doc()))
    theta = ev.parameters()
    moved = theta.theta_g.detach().clone()
    moved[1] = 5.0                                   # width far above its range, not projected
    with pytest.raises(GraphError, match=r"node 'planks' \(stripes\) in exact mode: parameter 'width'"):
        ev.maps(theta.replace(theta_g=moved))


def test_memory_check_applies_in_exact_mode():
    ev = Evaluator(graph_from_json(doc()), memory_limit=1 << 20)
    with pytest.raises(ResolutionError, match="needs about"):
        ev.maps(ev.parameters(), res=512)


def test_exact_mode_round_trips_through_the_document():
    d = doc()
    g = graph_from_json(copy.deepcopy(d))
    assert g.mode("planks") == "exact"
    assert g.to_json() == d
