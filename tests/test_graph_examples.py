"""The bundled example graphs (diffproxy/assets/graphs/): one or more per generator, each evaluates,
differentiates, round-trips and keeps its look across resolutions."""

import json

import pytest
import torch
import torch.nn.functional as F

from diffproxy.graph import Evaluator, load_graph, save_graph
from diffproxy.graph.examples import EXAMPLES_DIR
from graph_standins import standin_loader

GRAPH_DIR = EXAMPLES_DIR
GRAPHS = sorted(GRAPH_DIR.glob("*.json"))
PAPER_GENERATORS = {"brick", "tile_paraboloid", "tile_brick", "stripes", "scratches", "arc_pavement"}


def test_every_paper_generator_has_an_example_graph_using_several_filters():
    used: set[str] = set()
    for path in GRAPHS:
        g = load_graph(path)
        used |= {n.type for n in g.nodes.values() if n.kind == "generator"}
        filter_types = {n.type for n in g.nodes.values() if n.kind == "filter"}
        assert len(filter_types) >= 5, (path.name, filter_types)
        assert {"basecolor", "normal", "roughness", "height"} <= set(g.outputs), path.name
    assert PAPER_GENERATORS | {"pptbf"} <= used


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_example_graph_differentiates_into_its_generator_parameters_in_proxy_mode(path):
    g = load_graph(path)
    g.set_all_modes("proxy")
    ev = Evaluator(g, proxy_loader=standin_loader(res=16))
    theta = ev.parameters()
    maps = ev.maps(theta, res=32)
    sum(m.square().mean() for m in maps.values()).backward()
    grad = theta.theta_g.grad
    assert theta.theta_g.shape[-1] >= 4 and torch.isfinite(grad).all()
    assert (grad != 0).any(), "gradients reach the generator parameters through the proxy"


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_example_graph_evaluates_in_real_mode_with_gradients(path):
    g = load_graph(path)
    g.set_all_modes("real")
    ev = Evaluator(g)
    theta = ev.parameters()
    maps = ev.maps(theta, res=64)
    for name, img in maps.items():
        assert img.shape[-2:] == (64, 64) and torch.isfinite(img).all(), name
        assert 0.0 <= float(img.detach().min()) and float(img.detach().max()) <= 1.0, name
    assert maps["basecolor"].std() > 0.02 and maps["normal"].std() > 0.005
    sum(m.square().mean() for m in maps.values()).backward()
    grad = theta.theta_f.grad
    assert len(theta.refs_f) >= 10 and torch.isfinite(grad).all()
    assert (grad != 0).float().mean() > 0.8, [f"{r.node}.{r.name}" for r, d in zip(theta.refs_f, grad) if d == 0]


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_example_graph_saves_back_to_the_same_document(path, tmp_path):
    save_graph(load_graph(path), tmp_path / path.name)
    assert json.loads((tmp_path / path.name).read_text()) == json.loads(path.read_text())


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_example_graph_agrees_with_itself_at_twice_the_resolution(path):
    g = load_graph(path)
    ev = Evaluator(g)
    with torch.no_grad():
        lo, hi = ev.maps(res=128), ev.maps(res=256)
    errors = {name: float((F.avg_pool2d(hi[name], 2) - lo[name]).abs().mean()) for name in lo}
    assert max(errors.values()) < 0.04, errors
