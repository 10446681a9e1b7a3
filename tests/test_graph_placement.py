"""Placement of a generator's pattern: a quarter turn and an integer repeat, in the evaluator and
the graph JSON; both keep the map tileable and let gradients through."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from diffproxy.errors import GraphError
from diffproxy.graph import Evaluator, Placement, load_graph, parse_graph, place, resolve_graph_path, save_graph
from diffproxy.graph.placement import placement_candidates
from diffproxy.optimize.presets import get_preset
from diffproxy.progress import RunProgress

GRAPH = "red_brick"


def bricks(graph) -> torch.Tensor:
    with torch.no_grad():
        return Evaluator(graph).outputs(res=64, nodes=["bricks"])["bricks"]


def test_place_turns_and_repeats_exactly():
    img = torch.rand(2, 1, 16, 16)
    torch.testing.assert_close(place(img, Placement(90, 1)), torch.rot90(img, 1, dims=(2, 3)))
    half = torch.nn.functional.avg_pool2d(img, 2)
    torch.testing.assert_close(place(img, Placement(0, 2)), half.repeat(1, 1, 2, 2))
    assert place(img, Placement()) is img


def test_place_passes_gradients():
    img = torch.rand(1, 1, 8, 8, requires_grad=True)
    place(img, Placement(90, 2)).sum().backward()
    torch.testing.assert_close(img.grad, torch.ones_like(img))   # every pixel lands once per copy, averaged


def test_evaluator_applies_the_node_placement(tmp_path):
    graph = load_graph(GRAPH)
    plain = bricks(graph)
    graph.set_placement("bricks", Placement(90, 1))
    torch.testing.assert_close(bricks(graph), torch.rot90(plain, 1, dims=(2, 3)))
    graph.set_placement("bricks", Placement(0, 2))
    tiled = bricks(graph)
    torch.testing.assert_close(tiled[..., :32, :32], tiled[..., 32:, 32:])   # two copies per axis
    reloaded = load_graph(save_graph(graph, tmp_path / "g.json"))
    assert reloaded.placement("bricks") == Placement(0, 2)
    graph.set_placement("bricks", Placement())
    assert "placement" not in graph.to_json()["nodes"]["bricks"]


def test_placed_maps_stay_tileable():
    graph = load_graph(GRAPH)
    graph.set_placement("bricks", Placement(90, 3))
    a = bricks(graph)[0, 0].double().numpy()
    for m in (a, a.T):
        steps = np.abs(np.diff(m, axis=1)).mean(axis=0)
        assert np.abs(m[:, 0] - m[:, -1]).mean() <= steps.max() + 0.01


@pytest.mark.parametrize("placement, message", [
    ({"rotate": 45}, r"'placement.rotate': 45 is not one of \[0, 90\]"),
    ({"repeat": 0}, "'placement.repeat': 0 is less than the minimum of 1"),
    ({"repeat": 2.5}, "'placement.repeat': 2.5 is not of type 'integer'"),
    ({"flip": True}, "'placement.flip': unknown field")])
def test_bad_placements_are_named(placement, message):
    doc = json.loads(open(resolve_graph_path(GRAPH)).read())
    doc["nodes"]["bricks"]["placement"] = placement
    with pytest.raises(GraphError, match=message):
        parse_graph(json.dumps(doc), "bad.json")


def test_placement_on_a_filter_is_refused():
    doc = json.loads(open(resolve_graph_path(GRAPH)).read())
    filt = next(n for n, s in doc["nodes"].items() if s["type"] not in ("brick",))
    doc["nodes"][filt]["placement"] = {"rotate": 90}
    with pytest.raises(GraphError, match="generator nodes only"):
        parse_graph(json.dumps(doc), "bad.json")


def test_placement_from_json_checks_what_the_schema_does():
    assert Placement.from_json({"rotate": 90, "repeat": 3}, "here") == Placement(90, 3)
    for bad in ({"rotate": 180}, {"repeat": 9}, {"repeat": True}, {"turn": 1}):
        with pytest.raises(GraphError, match="here: "):
            Placement.from_json(bad, "here")


def test_candidates_cover_every_turn_and_repeat():
    assert placement_candidates((1, 2)) == [Placement(0, 1), Placement(90, 1), Placement(0, 2), Placement(90, 2)]


def test_init_search_finds_a_turned_and_repeated_pattern():
    from diffproxy.optimize.init_search import init_search
    from diffproxy.optimize.problem import Problem
    from diffproxy.perceptual import load_backbone

    preset = get_preset("quick")
    backbone = load_backbone("auto")
    for truth, res in ((Placement(90, 1), None), (Placement(0, 2), 32)):
        graph = load_graph(GRAPH)
        graph.set_params("bricks", {"bricks_x": 3, "bricks_y": 6})
        graph.set_placement("bricks", truth)
        target = Problem(graph, torch.zeros(1, 3, 64, 64), preset, backbone).render()
        graph.set_placement("bricks", Placement())
        problem = Problem(graph, target, preset, backbone)
        theta = problem.evaluator.parameters()
        found = init_search(problem, theta, samples=2, batch=3,
                            placements=placement_candidates((1, 2)), res=res, supersample=res is not None)
        assert found.placement == truth
        assert len(found.scores) == 4 and found.best_loss == pytest.approx(min(found.scores[truth]))
        if res is None:     # scored at 32² (drawn at 64², area-averaged), both images are rounded
            assert found.best_loss < 1e-6 < min(found.scores[Placement()])
        assert graph.placement("bricks") == Placement()          # the caller applies the winner


class HalfSizeLooksBest:
    """A coarse loss misled towards the pattern at half size (as the 32² one was on red_brick)."""

    def __init__(self, loss, graph):
        self.loss, self.graph = loss, graph

    def gray_feature(self, render: torch.Tensor) -> torch.Tensor:
        return self.loss.gray_feature(render) - (10.0 if self.graph.placement("bricks").repeat == 2 else 0.0)


def test_a_placement_the_coarse_search_prefers_is_not_kept_when_full_resolution_says_otherwise(backbone):
    from diffproxy.optimize.init_search import init_search
    from diffproxy.optimize.problem import Problem

    preset = get_preset("quick")
    graph = load_graph(GRAPH)
    graph.set_params("bricks", {"bricks_x": 3, "bricks_y": 6})
    target = Problem(graph, torch.zeros(1, 3, 64, 64), preset, backbone).render()
    problem = Problem(graph, target, preset, backbone)
    full_loss_at = problem.loss_at

    def loss_at(res):
        loss, r = full_loss_at(res)
        return (HalfSizeLooksBest(loss, graph) if r < preset.res else loss), r

    problem.loss_at = loss_at
    theta = problem.evaluator.parameters()

    def search(confirm: int):
        return init_search(problem, theta, samples=2, batch=3, placements=placement_candidates((1, 2)), res=32,
                           supersample=True, confirm=confirm)

    misled = search(confirm=0)
    assert misled.placement.repeat == 2 and not misled.confirmed
    found = search(confirm=2)
    assert found.placement == Placement()
    assert set(found.confirmed) == set(found.scores)      # each placement's best two, and the start with its own
    assert {p: len(c) for p, c in found.confirmed.items()} == {p: 2 + (p == Placement()) for p in found.scores}
    assert found.confirmed[Placement()][0] == pytest.approx(found.best_loss, abs=1e-6) and found.best_loss < 1e-6
    torch.testing.assert_close(found.theta_g, theta.theta_g.detach())      # the graph's own θ_g, the truth
    assert graph.placement("bricks") == Placement()


class CountingProgress(RunProgress):
    """A progress bar that only counts the units it is told of."""

    def __init__(self):
        super().__init__(enabled=False)
        self.units = 0

    def update(self, units: float = 1, **postfix: float) -> None:
        self.units += units


@pytest.mark.parametrize("res, confirm", [(None, 2), (16, 2), (16, 5)])
def test_the_init_search_scores_as_many_renders_as_it_plans(backbone, res, confirm):
    from diffproxy.optimize.init_search import init_search, search_renders
    from diffproxy.optimize.problem import Problem

    preset = dataclasses.replace(get_preset("quick"), res=32, scales=(32,))
    graph = load_graph(GRAPH)
    problem = Problem(graph, torch.rand(1, 3, 32, 32), preset, backbone)
    placements = placement_candidates((1, 2))
    progress = CountingProgress()
    found = init_search(problem, problem.evaluator.parameters(), samples=3, batch=2, progress=progress,
                        placements=placements, res=res, supersample=True, confirm=confirm)
    assert progress.units == search_renders(problem, 3, placements, res, confirm)
    assert sum(map(len, found.confirmed.values())) == (4 * min(confirm, 3) + 1 if res else 0)


def test_the_placement_kept_is_the_lowest_after_a_count_scan_under_each_leader(backbone):
    from diffproxy.optimize.init_search import init_search, rescan_placements
    from diffproxy.optimize.problem import Problem
    from diffproxy.optimize.scan import coordinate_scan

    preset = dataclasses.replace(get_preset("quick"), res=32, scales=(32,))
    graph = load_graph(GRAPH)
    graph.set_params("bricks", {"bricks_x": 3, "bricks_y": 6})
    target = Problem(graph, torch.zeros(1, 3, 32, 32), preset, backbone).render()
    graph.set_params("bricks", {"bricks_x": 4, "bricks_y": 8})        # the start: the counts wrong
    problem = Problem(graph, target, preset, backbone)
    sample_score = problem.loss.gray_feature                          # the samples' ranking, rigged: the
    bonus = {Placement(0, 2): 10.0, Placement(): 5.0}                 # pattern at half size scores best
    problem.loss.gray_feature = lambda render: sample_score(render) - bonus.get(graph.placement("bricks"), 0.0)
    theta = problem.evaluator.parameters()
    found = init_search(problem, theta, samples=0, batch=2, placements=placement_candidates((1, 2)))
    assert found.placement == Placement(0, 2)                        # without the rescan: the wrong one
    leaders = found.leaders(2)
    assert [p for p, _, _ in leaders] == [Placement(0, 2), Placement()]

    def count_scan():
        return coordinate_scan(problem, problem.evaluator.parameters(), radius=2, floats=0, sweeps=2)

    rescanned = {r.placement: r for r in rescan_placements(problem, theta, leaders, count_scan)}
    assert graph.placement("bricks") == Placement()                   # after the scans: the right one,
    assert {k: graph.params("bricks")[k] for k in ("bricks_x", "bricks_y")} == {"bricks_x": 3, "bricks_y": 6}
    assert rescanned[Placement()].loss < 1e-6 < rescanned[Placement(0, 2)].loss  # with its counts found
    assert rescanned[Placement()].full_loss < 1e-6 < rescanned[Placement(0, 2)].full_loss


def test_a_saved_rescan_is_reused_only_for_its_own_placement_and_start(backbone):
    from diffproxy.optimize.init_search import init_search, rescan_placements
    from diffproxy.optimize.problem import Problem
    from diffproxy.optimize.scan import coordinate_scan

    preset = dataclasses.replace(get_preset("quick"), res=32, scales=(32,))
    graph = load_graph(GRAPH)
    graph.set_params("bricks", {"bricks_x": 3, "bricks_y": 6})
    target = Problem(graph, torch.zeros(1, 3, 32, 32), preset, backbone).render()
    graph.set_params("bricks", {"bricks_x": 4, "bricks_y": 8})
    problem = Problem(graph, target, preset, backbone)
    theta = problem.evaluator.parameters()
    leaders = init_search(problem, theta, samples=0, batch=2, placements=placement_candidates((1, 2))).leaders(2)
    scans = []

    def count_scan():
        scans.append(graph.placement("bricks"))
        return coordinate_scan(problem, problem.evaluator.parameters(), radius=1, floats=0, sweeps=1)

    saved = []
    first = rescan_placements(problem, theta, leaders, count_scan, save=saved.append)
    kept = graph.to_json()
    assert saved == first and len(scans) == 2
    reused = []
    graph.set_all_modes("proxy")                     # as an init search through the proxies leaves it
    again = rescan_placements(problem, theta, leaders, count_scan, saved, reused=lambda: reused.append(1))
    assert again == first and len(scans) == 2 and len(reused) == 2   # nothing rescanned, and the graph as
    assert graph.to_json() == kept and graph.mode("bricks") == "real"  # a scan leaves it: its mode too
    other = dataclasses.replace(saved[1], start="0" * 16)            # a scan from another start: not reused
    rescan_placements(problem, theta, leaders, count_scan, [saved[0], other])
    assert scans[2:] == [leaders[1][0]] and graph.to_json() == kept


def test_near_ties_are_the_placements_within_the_margin_from_both_starts_less_the_kept_result():
    from diffproxy.optimize.init_search import ScannedPlacement, near_ties

    def scanned(placement, full_loss):
        return ScannedPlacement(placement, "0" * 16, {}, full_loss, full_loss, {})

    best, close, far = scanned(Placement(90, 1), 0.2801), scanned(Placement(), 0.2812), scanned(Placement(0, 2), 0.2921)
    assert near_ties([close, best, far], 0.01) == [(close, "scanned"), (close, "sample"), (best, "sample")]
    assert near_ties([close, best, far], 0.05) == [(close, "scanned"), (close, "sample"), (best, "sample"),
                                                   (far, "scanned"), (far, "sample")]
    assert near_ties([close, best, far], 0.0) == [] and near_ties([], 0.01) == []
