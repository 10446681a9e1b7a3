"""`auto` graph choice: candidates scored by Stage I plus the init search, best first."""

import dataclasses

import pytest
import torch

from diffproxy.errors import DiffproxyError
from diffproxy.graph import load_graph, resolve_graph_path
from diffproxy.optimize.graph_choice import rank_graphs, scoring_preset
from diffproxy.optimize.presets import get_preset
from diffproxy.optimize.problem import Problem
from diffproxy.optimize.target import Target
from graph_standins import standin_loader

PRESET = dataclasses.replace(get_preset("quick"), res=32, scales=(32,), stage1_steps=2, init_samples=3, init_batch=4,
                             placement_repeats=(1,))


@pytest.fixture(scope="module")
def brick_target(backbone):
    graph = load_graph("red_brick")
    with torch.no_grad():
        image = Problem(graph, torch.zeros(1, 3, 32, 32), PRESET, backbone).render()
    return Target(image, "red_brick render", [])


def test_scoring_preset_stops_after_the_init_search():
    cheap = scoring_preset(PRESET)
    assert (cheap.stage1_steps, cheap.init_samples) == (PRESET.stage1_steps, PRESET.init_samples)
    assert cheap.stage2_steps == cheap.stage3_steps == cheap.polish_radius == 0


def test_the_graph_that_made_the_target_ranks_first(brick_target, backbone):
    ranking = rank_graphs(["scratched_metal", "red_brick", "wood_planks"],
                          brick_target, PRESET, backbone, progress=False, proxy_loader=standin_loader(32))
    assert [s.name for s in ranking][0] == load_graph("red_brick").name
    assert len(ranking) == 3 and ranking[0].loss < ranking[1].loss <= ranking[2].loss
    assert ranking[0].loss == pytest.approx(ranking[0].feature + PRESET.style_weight * ranking[0].style)
    assert set(ranking[0].placement) == set(load_graph("red_brick").generator_nodes())


def test_graphs_that_cannot_be_scored_are_left_out_or_named(brick_target, backbone, capsys):
    def only_bricks(name):
        if name != "brick":
            raise DiffproxyError(f"no proxy for {name}")
        return standin_loader(32)(name)

    ranking = rank_graphs(["red_brick", "scratched_metal"], brick_target, PRESET, backbone,
                          progress=False, proxy_loader=only_bricks)
    assert [s.source for s in ranking] == [str(resolve_graph_path("red_brick"))]
    assert "left out of the ranking" in capsys.readouterr().err
    with pytest.raises(DiffproxyError, match="no graph could be scored against 'red_brick render'"):
        rank_graphs(["scratched_metal"], brick_target, PRESET, backbone, progress=False,
                    proxy_loader=only_bricks)


def test_optimize_auto_ranks_then_optimises_the_best(tmp_path, backbone):
    from diffproxy.optimize.graph_choice import RANKING_FILE, optimize_auto
    from PIL import Image

    graph = load_graph("red_brick")
    with torch.no_grad():
        image = Problem(graph, torch.zeros(1, 3, 32, 32), PRESET, backbone).render()[0]
    photo = tmp_path / "photo.png"
    Image.fromarray((image.permute(1, 2, 0).numpy() * 255).round().astype("uint8")).save(photo)
    out = tmp_path / "auto"
    ranking, results = optimize_auto(photo, out, ["wood_planks", "red_brick"], top=1, preset=PRESET, method="match",
                                     progress=False, proxy_loader=standin_loader(32), backbone=backbone)
    assert ranking[0].name == graph.name and len(results) == 1
    assert (out / RANKING_FILE).is_file() and results[0].out_dir.parent == out
    assert (results[0].out_dir / "report.html").is_file()
    again, _ = optimize_auto(photo, out, ["wood_planks", "red_brick"], top=1, preset=PRESET, method="match",
                             resume=True, progress=False, proxy_loader=standin_loader(32), backbone=backbone)
    assert again == ranking                          # resumed: the stored ranking, not a new one
    with pytest.raises(DiffproxyError, match="--top must be a positive integer"):
        optimize_auto(photo, out, ["red_brick"], top=0, preset=PRESET)
    with pytest.raises(DiffproxyError, match="no candidate graphs"):
        optimize_auto(photo, out, [], preset=PRESET)


def test_a_stored_ranking_is_reused_only_for_the_same_target_content(tmp_path, monkeypatch):
    """The ranking beside a run identifies its photo by SHA-256 (as the run's own state does): the
    same photo moved is reused, another photo at the same path is ranked afresh."""
    import json

    import numpy as np
    from PIL import Image

    from diffproxy.optimize import graph_choice

    photo = tmp_path / "photo.png"
    Image.fromarray(np.full((32, 32, 3), 100, np.uint8)).save(photo)
    calls = []

    def fake_rank(names, target, *args, **kwargs):
        calls.append(target.sha256)
        return [graph_choice.GraphScore(names[0], names[0], 1.0, 1.0, 0.0, {}, 0.1)]

    monkeypatch.setattr(graph_choice, "rank_graphs", fake_rank)
    path = tmp_path / "out" / "ranking.json"
    graph_choice.ranked(path, photo, ["red_brick"], PRESET, None, reuse=True)
    assert json.loads(path.read_text())["target_sha256"] == calls[0]
    moved = tmp_path / "moved.png"
    moved.write_bytes(photo.read_bytes())
    graph_choice.ranked(path, moved, ["red_brick"], PRESET, None, reuse=True)
    assert len(calls) == 1                                   # same content elsewhere: reused
    Image.fromarray(np.full((32, 32, 3), 200, np.uint8)).save(photo)
    graph_choice.ranked(path, photo, ["red_brick"], PRESET, None, reuse=True)
    assert len(calls) == 2 and calls[1] != calls[0]          # same path, other content: ranked again
