"""Graph evaluation: gradients, real/proxy switching, batching, caching, resampling, clear errors."""

import math

import numpy as np
import pytest
import torch

from diffproxy import generators
from diffproxy.errors import CheckpointError, GraphError, ResolutionError
from diffproxy.graph import Evaluator, estimate_bytes, graph_from_json, resample_wrap
from graph_standins import StandInProxy, assert_batch_matches_singles, standin_loader

RES = 32


def doc() -> dict:
    """Every filter parameter sits away from kinks and clamps so each one has a gradient."""
    return {
        "resolution": RES,
        "nodes": {
            "bricks": {"type": "brick", "params": {"bricks_x": 4, "bricks_y": 8, "bevel": 0.3}, "optimize": True},
            "grain": {"type": "clouds", "params": {"scale": 4, "seed": 3}},
            "shade": {"type": "levels", "inputs": {"input": "bricks"}, "optimize": True,
                      "params": {"in_low": 0.05, "in_mid": 0.4, "in_high": 0.95, "out_low": 0.1, "out_high": 0.9}},
            "dirty": {"type": "blend", "inputs": {"foreground": "grain", "background": "shade"},
                      "params": {"mode": "multiply", "opacity": 0.6}, "optimize": True},
            "color": {"type": "hsl", "inputs": {"input": "tint"}, "optimize": True,
                      "params": {"hue": 0.45, "saturation": 0.6, "lightness": 0.45}},
            "tint": {"type": "uniform_color", "params": {"r": 0.6, "g": 0.3, "b": 0.2, "channels": "rgb"},
                     "optimize": True},
            "albedo": {"type": "blend", "inputs": {"foreground": "color", "background": "dirty"},
                       "params": {"mode": "multiply", "opacity": 0.7}, "optimize": True},
            "bumps": {"type": "normal", "inputs": {"input": "dirty"}, "params": {"intensity": 2.0}, "optimize": True},
        },
        "outputs": {"basecolor": "albedo", "normal": "bumps", "roughness": "shade", "height": "dirty"},
    }


def loss_of(maps) -> torch.Tensor:
    w = torch.linspace(0.5, 1.5, RES)
    return sum((m * w).square().mean() for m in maps.values())


def test_maps_have_the_documented_shapes_and_defaults():
    maps = Evaluator(graph_from_json(doc())).maps()
    assert {k: tuple(v.shape) for k, v in maps.items()} == {
        "basecolor": (1, 3, RES, RES), "normal": (1, 3, RES, RES), "roughness": (1, 1, RES, RES),
        "metallic": (1, 1, RES, RES), "height": (1, 1, RES, RES)}
    assert torch.all(maps["metallic"] == 0.0)
    d = doc()
    del d["outputs"]["normal"], d["outputs"]["roughness"]
    d["outputs"]["basecolor"] = "dirty"                        # a gray basecolor is replicated
    maps = Evaluator(graph_from_json(d)).maps()
    assert torch.all(maps["roughness"] == 1.0)
    assert torch.equal(maps["normal"][0, :, 0, 0], torch.tensor([0.5, 0.5, 1.0]))
    assert torch.equal(maps["basecolor"][:, 0], maps["basecolor"][:, 2])


def test_gradients_reach_every_filter_parameter_in_real_mode():
    ev = Evaluator(graph_from_json(doc()))
    theta = ev.parameters()
    loss_of(ev.maps(theta)).backward()
    assert len(theta.refs_f) == 14
    zero = [f"{r.node}.{r.name}" for r, g in zip(theta.refs_f, theta.theta_f.grad) if g == 0]
    assert zero == []
    assert theta.theta_g.grad is None                          # the real generator is not differentiable


def test_gradients_reach_every_generator_parameter_in_proxy_mode():
    g = graph_from_json(doc())
    g.set_mode("bricks", "proxy")
    ev = Evaluator(g, proxy_loader=standin_loader(res=16))
    theta = ev.parameters()
    loss_of(ev.maps(theta)).backward()
    assert theta.theta_g.grad.shape == (len(theta.refs_g),)
    assert torch.all(theta.theta_g.grad != 0) and torch.all(theta.theta_f.grad.abs().sum() > 0)


def test_real_mode_rounds_theta_and_matches_the_generator():
    g = graph_from_json(doc())
    ev = Evaluator(g)
    theta = ev.parameters()
    ref = next(r for r in theta.refs_g if r.name == "bricks_x")
    with torch.no_grad():
        theta.theta_g[theta.refs_g.index(ref)] = (6.4 - ref.spec.artist_low) / ref.spec.span
    out = ev.outputs(theta, nodes=["bricks"])["bricks"]
    expect = generators.get("brick").render({**g.params("bricks"), "bricks_x": 6}, RES, seed=0)
    np.testing.assert_array_equal(out[0, 0].numpy(), expect)


def test_real_renders_are_cached_per_theta(monkeypatch):
    gen = generators.get("brick")
    calls = []
    original = gen.render_batch
    monkeypatch.setattr(gen, "render_batch", lambda ps, res, seed: calls.append(len(ps)) or original(ps, res, seed))
    ev = Evaluator(graph_from_json(doc()))
    theta = ev.parameters()
    ev.maps(theta)
    ev.maps(theta)
    assert calls == [1]
    with torch.no_grad():
        theta.theta_g += 0.2
    ev.maps(theta)
    assert calls == [1, 1]



def test_the_render_cache_keeps_the_newest_within_its_bytes(monkeypatch):
    gen = generators.get("brick")
    calls = []
    original = gen.render_batch
    monkeypatch.setattr(gen, "render_batch", lambda ps, res, seed: calls.extend(p["bricks_y"] for p in ps)
                        or original(ps, res, seed))
    image = RES * RES * 4                       # one float32 render; the clouds source takes one too
    ev = Evaluator(graph_from_json(doc()), cache_bytes=4 * image)
    theta = ev.parameters()
    rows = theta.refs_g.index(next(r for r in theta.refs_g if r.name == "bricks_y"))

    def render(count: int) -> None:
        with torch.no_grad():
            theta.theta_g[rows] = (count - theta.refs_g[rows].spec.artist_low) / theta.refs_g[rows].spec.span
        ev.maps(theta)

    for count in (5, 6, 7, 8, 9):
        render(count)
    calls.clear()
    for count in (9, 8, 7):                     # the newest three fit beside the clouds
        render(count)
    assert calls == []
    render(5)                                   # the oldest was dropped
    assert calls == [5]
def test_switching_modes_changes_the_source_and_switching_back_restores_it():
    g = graph_from_json(doc())
    ev = Evaluator(g, proxy_loader=standin_loader(res=16))
    real = ev.maps()["height"]
    g.set_mode("bricks", "proxy")
    proxy = ev.maps()["height"]
    g.set_mode("bricks", "real")
    assert torch.equal(ev.maps()["height"], real)
    assert (proxy - real).abs().mean() > 0.01


@pytest.mark.parametrize("mode", ["real", "proxy"])
def test_batched_theta_matches_one_set_at_a_time(mode):
    g = graph_from_json(doc())
    g.set_mode("bricks", mode)
    ev = Evaluator(g, proxy_loader=standin_loader(res=16))
    theta = ev.parameters()
    draws = theta.sample_g(3, seed=5)
    assert draws.shape == (3, len(theta.refs_g)) and 0.0 <= draws.min() and draws.max() <= 1.0
    batched = assert_batch_matches_singles(ev, theta, draws)
    assert batched["basecolor"].shape == (3, 3, RES, RES)


def test_outputs_are_the_same_with_and_without_autograd():
    ev = Evaluator(graph_from_json(doc()))
    with torch.no_grad():
        a = ev.maps()
    b = ev.maps(ev.parameters())
    for name in a:
        torch.testing.assert_close(a[name], b[name].detach())


def test_projection_clamps_and_write_back_rounds_integers():
    g = graph_from_json(doc())
    theta = Evaluator(g).parameters()
    with torch.no_grad():
        theta.theta_f.fill_(1.7)
        theta.theta_g.fill_(-0.3)
    theta.project_()
    assert theta.theta_f.min() == 1.0 and theta.theta_g.max() == 0.0
    theta.write_to(g)
    assert g.params("bricks")["bricks_x"] == generators.get("brick").space["bricks_x"].artist_low
    assert g.params("shade")["out_high"] == 1.0


def test_missing_proxy_names_the_node():
    g = graph_from_json(doc())
    g.set_mode("bricks", "proxy")

    def no_proxy(name):
        raise CheckpointError(f"no shipped proxy '{name}'")

    with pytest.raises(GraphError, match=r"node 'bricks' \(brick\) is in proxy mode but its proxy 'brick' cannot be"):
        Evaluator(g, proxy_loader=no_proxy).maps()


def test_proxy_for_another_space_or_seed_is_refused():
    g = graph_from_json(doc())
    g.set_mode("bricks", "proxy")
    foreign = StandInProxy("brick")
    foreign.space = generators.get("tile_brick").space
    with pytest.raises(GraphError, match="node 'bricks': proxy 'brick' was trained on another parameter space"):
        Evaluator(g, proxy_loader=lambda name: foreign).maps()
    with pytest.raises(GraphError, match=r"imitates generator seed 7 .* set the node's \"seed\" to 7"):
        Evaluator(g, proxy_loader=standin_loader(seed=7)).maps()


def test_nan_theta_names_the_node_and_parameter():
    ev = Evaluator(graph_from_json(doc()))
    theta = ev.parameters()
    with torch.no_grad():
        theta.theta_f[theta.refs_f.index(next(r for r in theta.refs_f if r.name == "opacity"))] = math.nan
    with pytest.raises(GraphError, match="node 'dirty', parameter 'opacity': value is NaN or Inf"):
        ev.maps(theta)


def test_non_finite_node_output_names_the_node(monkeypatch):
    gen = generators.get("brick")
    monkeypatch.setattr(gen, "render_batch", lambda ps, res, seed: np.full((len(ps), res, res), np.inf, np.float32))
    with pytest.raises(GraphError, match=r"node 'bricks' \(brick\) produced NaN or Inf"):
        Evaluator(graph_from_json(doc())).maps()
    with pytest.raises(GraphError, match=r"node 'grain' \(clouds\) override produced NaN"):
        Evaluator(graph_from_json(doc())).maps(overrides={"grain": torch.full((1, 1, RES, RES), math.nan),
                                                          "bricks": torch.zeros(1, 1, RES, RES)})


def test_wrong_channel_count_on_an_output_is_named():
    d = doc()
    d["outputs"]["normal"] = "shade"
    with pytest.raises(GraphError, match=r"output 'normal' \(node 'shade'\) has 1 channel\(s\), expected 3"):
        Evaluator(graph_from_json(d)).maps()


def test_resolution_that_does_not_fit_fails_early_with_the_estimate():
    ev = Evaluator(graph_from_json(doc()), memory_limit=1 << 20)
    with pytest.raises(ResolutionError, match=r"at 512x512 .* needs about .* GiB \(estimate\) but only 0.0 GiB"):
        ev.maps(res=512)
    assert estimate_bytes(8, 512, grad=True) > estimate_bytes(8, 512, grad=False) > estimate_bytes(8, 256, grad=False)
    assert estimate_bytes(8, 256, batch=4) == 4 * estimate_bytes(8, 256)


def test_graph_evaluates_at_another_resolution_and_proxy_output_is_resampled():
    g = graph_from_json(doc())
    g.set_mode("bricks", "proxy")
    maps = Evaluator(g, proxy_loader=standin_loader(res=16)).maps(res=48)
    assert maps["height"].shape == (1, 1, 48, 48)


def test_resample_wrap_is_seamless_and_exact_on_box_reductions():
    n = 24
    x = (torch.arange(n) + 0.5) / n
    img = torch.sin(2 * math.pi * x)[None, None, None, :].expand(1, 1, n, n)
    up = resample_wrap(img, 40)
    x40 = (torch.arange(40) + 0.5) / 40
    assert (up[0, 0, 0] - torch.sin(2 * math.pi * x40)).abs().max() < 0.02   # no clamp at the borders
    big = torch.rand(2, 3, 64, 64)
    torch.testing.assert_close(resample_wrap(big, 16), big.reshape(2, 3, 16, 4, 16, 4).mean((3, 5)))
    assert resample_wrap(big, 64) is big
