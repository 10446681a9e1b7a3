"""The hybrid optimiser (`ours`), its proxy-free ablation (`exact`) and the paper's pipeline
(`ours_paper`): which stages run, what each moves, and the fallback for generators without an
exact version."""

import dataclasses

import numpy as np
import pytest
import torch
from PIL import Image

from diffproxy.errors import DiffproxyError
from diffproxy.graph import load_graph
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.methods import METHODS
from diffproxy.optimize.problem import Problem
from graph_standins import standin_loader

TINY = dataclasses.replace(get_preset("quick"), res=32, scales=(32,), stage1_steps=2, stage2_steps=3,
                           stage3_steps=6, init_samples=4, init_batch=4, checkpoint_every=2, polish_sweeps=1,
                           polish_floats=3, polish_joint=(1,), polish_restart=False, lr_exact=0.05,
                           hybrid_joint=(1,), hybrid_floats=3, hybrid_scan_sweeps=1, hybrid_local_radius=1,
                           hybrid_local_sweeps=1)
WOOD = "wood_planks"


@pytest.fixture(scope="module")
def wood_target(tmp_path_factory, backbone):
    g = load_graph(WOOD)
    g.set_params("planks", {"stripes": 7, "width": 0.6, "softness": 0.5})
    with torch.no_grad():
        render = Problem(g, torch.zeros(1, 3, 32, 32), TINY, backbone).render()[0].permute(1, 2, 0).numpy()
    path = tmp_path_factory.mktemp("wood") / "target.png"
    Image.fromarray((render * 255).round().astype(np.uint8)).save(path)
    return path


def no_proxies(name):
    raise DiffproxyError(f"no proxy '{name}' in this test")


def planks(params: dict) -> dict:
    return params["planks"]


def on_grid(value: float, spec, points: int) -> bool:
    """Whether a raw value is one of the `points` evenly spaced values of its artist range."""
    x = (value - spec.artist_low) / spec.span
    return abs(x * (points - 1) - round(x * (points - 1))) < 1e-6


def test_hybrid_tunes_continuous_generator_parameters_through_the_exact_generator(tmp_path, wood_target, backbone):
    out = tmp_path / "run"
    r = run(WOOD, wood_target, preset=TINY, method="ours", out_dir=out, backbone=backbone,
            proxy_loader=standin_loader(32), progress=False)
    assert list(r.stages) == ["stage1", "init_search", "stage2", "polish", "carry", "stage3"]
    after_stage2 = load_graph(out / "stages" / "stage2.json").params("planks")
    after_polish = load_graph(out / "stages" / "polish.json").params("planks")
    # the polish's wide scan, then its local scan (counts only); each continuous parameter keeps
    # Stage II's value or lands on the exact node's grid (`hybrid_floats`: 3 values here)
    polish = r.stages["polish"]
    assert polish.wide["best_loss"] <= polish.wide["initial_loss"]
    assert polish.best_loss <= polish.initial_loss
    space = load_graph(WOOD).nodes["planks"].definition.space
    for name in ("width", "softness"):
        spec = next(s for s in space.specs if s.name == name)
        assert after_polish[name] == pytest.approx(after_stage2[name], abs=1e-6) or on_grid(after_polish[name], spec, 3)
    final = planks(r.final_params)
    # Stage III moves the continuous ones by gradient and leaves the counts where the search (and
    # the near-tied placements' finishes, `carry`) put them
    before = load_graph(out / "stages" / "carry.json").params("planks")
    assert any(final[k] != pytest.approx(before[k], abs=1e-4) for k in ("width", "softness"))
    assert (final["stripes"], final["shift"]) == (before["stripes"], before["shift"])
    assert r.stages["stage3"].best_loss < r.stages["stage3"].initial_loss
    assert r.stages["stage3"].nan_steps == []


def test_the_polish_grid_is_set_per_node(backbone):
    from diffproxy.optimize.scan import scan_blocks

    problem = Problem(load_graph(WOOD), torch.zeros(1, 3, 32, 32), TINY, backbone)
    theta = problem.evaluator.parameters()
    floats = [j for j, ref in enumerate(theta.refs_g) if ref.spec.kind == "float" and not ref.spec.is_fixed]
    assert floats
    for node_floats, points in ((None, 11), ({"planks": 3}, 3), ({"planks": 0}, 0), ({"elsewhere": 3}, 11)):
        _, candidates = scan_blocks(theta, None, 11, 1, node_floats)
        assert {len(candidates(j, 0.5)) for j in floats} == {points}


def test_exact_ablation_needs_no_proxy(wood_target, backbone):
    r = run(WOOD, wood_target, preset=TINY, method="exact", backbone=backbone, proxy_loader=no_proxies,
            progress=False)
    assert list(r.stages) == ["stage1", "init_search", "polish", "carry", "stage3"]
    assert r.stages["init_search"].samples == TINY.init_samples
    assert r.final_loss["feature"] < r.initial_loss["feature"]
    assert planks(r.final_params) != planks(r.initial_params)


def test_paper_pipeline_keeps_generators_fixed_in_stage_iii(tmp_path, wood_target, backbone):
    out = tmp_path / "run"
    coarse = dataclasses.replace(TINY, init_search_res=16, init_confirm=2)   # the init search scored at 16²
    r = run(WOOD, wood_target, preset=coarse, method="ours_paper", out_dir=out, backbone=backbone,
            proxy_loader=standin_loader(32), progress=False)
    assert list(r.stages) == ["stage1", "init_search", "stage2", "stage3"]
    search = r.stages["init_search"]    # each placement's best two re-scored at 32², the lowest there won
    assert search.placements == 4 and search.confirmed == 2 * 4 + 1   # and the start
    assert search.rescanned is None                                 # the paper's stages have no count scan
    assert search.best_loss <= search.initial_loss
    assert planks(r.final_params) == load_graph(out / "stages" / "stage2.json").params("planks")


def test_ours_polish_rescans_its_leading_placements_only_when_the_preset_says_so(wood_target, backbone):
    results = {n: run(WOOD, wood_target, preset=dataclasses.replace(TINY, placement_rescan=n), method="ours_polish",
                      backbone=backbone, proxy_loader=standin_loader(32), progress=False).stages["init_search"]
               for n in (0, 2)}
    assert results[0].rescanned is None and results[2].carried is None   # ours_polish finishes no near tie
    rescanned = {(q["rotate"], q["repeat"]): q["full_loss"] for q in results[2].rescanned}
    kept = (results[2].placement["rotate"], results[2].placement["repeat"])
    assert len(rescanned) == 2 and rescanned[kept] == min(rescanned.values())


def test_a_generator_without_an_exact_version_falls_back_to_the_polish_grid(tmp_path, backbone, monkeypatch):
    from diffproxy.generators.brick import BrickGenerator

    monkeypatch.setattr(BrickGenerator, "has_torch", property(lambda self: False))   # a black-box generator
    g = load_graph("red_brick")
    assert not g.nodes["bricks"].definition.has_torch
    with torch.no_grad():
        img = Problem(g, torch.zeros(1, 3, 32, 32), TINY, backbone).render()
    problem = Problem(g, img, TINY, backbone)
    assert problem.exact_nodes() == frozenset()
    out = tmp_path / "run"
    r = run("red_brick", tmp_target(tmp_path, img), preset=dataclasses.replace(TINY, polish_floats=2), method="ours",
            out_dir=out, backbone=backbone, proxy_loader=standin_loader(32), progress=False)
    # the wide scan gridded its continuous parameters on `polish_floats` (2 values: the ends of the
    # range; an exact node's would get `hybrid_floats`, 3), and Stage III moved the filters only
    after_polish = load_graph(out / "stages" / "polish.json").params("bricks")
    after_stage2 = load_graph(out / "stages" / "stage2.json").params("bricks")
    space = g.nodes["bricks"].definition.space
    floats = [s for s in space.specs if s.kind == "float" and not s.is_fixed]
    assert all(after_polish[s.name] == pytest.approx(after_stage2[s.name], abs=1e-6) or on_grid(after_polish[s.name], s, 2)
               for s in floats)
    assert r.final_params["bricks"] == after_polish
    assert r.stages["stage3"].nan_steps == []


def tmp_target(tmp_path, img: torch.Tensor):
    path = tmp_path / "target.png"
    Image.fromarray((img[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)).save(path)
    return path


def test_method_lists_agree():
    from diffproxy.cli import build_parser
    needs_proxies = {name for name, m in METHODS.items() if m.needs_proxies}
    assert needs_proxies == {"ours", "ours_paper", "ours_polish"} and {"exact", "match", "cmaes", "grid"} <= set(METHODS)
    parser = build_parser()
    for command in ("optimize", "demo"):
        sub = parser._subparsers._group_actions[0].choices[command]
        method = next(a for a in sub._actions if a.dest == "method")
        assert tuple(method.choices) == tuple(METHODS)
