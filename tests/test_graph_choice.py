"""`auto` graph choice: candidates scored by Stage I plus the init search, best first."""

import dataclasses

import pytest
import torch

from diffproxy.errors import DiffproxyError
from diffproxy.graph import load_graph
from diffproxy.optimize.graph_choice import rank_graphs, scoring_preset
from diffproxy.optimize.presets import get_preset
from diffproxy.optimize.problem import Problem
from diffproxy.optimize.target import Target
from diffproxy.perceptual import load_backbone
from graph_standins import standin_loader

PRESET = dataclasses.replace(get_preset("quick"), res=32, scales=(32,), stage1_steps=2, init_samples=3, init_batch=4,
                             placement_repeats=(1,))


@pytest.fixture(scope="module")
def backbone():
    return load_backbone("auto")


@pytest.fixture(scope="module")
def brick_target(backbone):
    graph = load_graph("graphs/red_brick.json")
    with torch.no_grad():
        image = Problem(graph, torch.zeros(1, 3, 32, 32), PRESET, backbone).render()
    return Target(image, "red_brick render", [])


def test_scoring_preset_stops_after_the_init_search():
    cheap = scoring_preset(PRESET)
    assert (cheap.stage1_steps, cheap.init_samples) == (PRESET.stage1_steps, PRESET.init_samples)
    assert cheap.stage2_steps == cheap.stage3_steps == cheap.polish_radius == 0


def test_the_graph_that_made_the_target_ranks_first(brick_target, backbone):
    ranking = rank_graphs(["graphs/scratched_metal.json", "graphs/red_brick.json", "graphs/wood_planks.json"],
                          brick_target, PRESET, backbone, progress=False, proxy_loader=standin_loader(32))
    assert [s.name for s in ranking][0] == load_graph("graphs/red_brick.json").name
    assert len(ranking) == 3 and ranking[0].loss < ranking[1].loss <= ranking[2].loss
    assert ranking[0].loss == pytest.approx(ranking[0].feature + PRESET.style_weight * ranking[0].style)
    assert set(ranking[0].placement) == set(load_graph("graphs/red_brick.json").generator_nodes())


def test_graphs_that_cannot_be_scored_are_left_out_or_named(brick_target, backbone, capsys):
    def only_bricks(name):
        if name != "brick":
            raise DiffproxyError(f"no proxy for {name}")
        return standin_loader(32)(name)

    ranking = rank_graphs(["graphs/red_brick.json", "graphs/scratched_metal.json"], brick_target, PRESET, backbone,
                          progress=False, proxy_loader=only_bricks)
    assert [s.source for s in ranking] == ["graphs/red_brick.json"]
    assert "left out of the ranking" in capsys.readouterr().err
    with pytest.raises(DiffproxyError, match="no graph could be scored against 'red_brick render'"):
        rank_graphs(["graphs/scratched_metal.json"], brick_target, PRESET, backbone, progress=False,
                    proxy_loader=only_bricks)
