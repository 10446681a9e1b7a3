"""The optimiser: stages, resume, NaN safety, baselines, targets, outputs."""

import dataclasses
import json
import math
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from PIL import Image

from diffproxy.errors import CheckpointError, DiffproxyError, ImageError
from diffproxy.graph import load_graph
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.problem import Problem
from diffproxy.optimize.summary import StageSummary
from diffproxy.optimize.target import load_target
from diffproxy.perceptual import load_backbone
from diffproxy.search import FileStore, HistoryRecord, run_adam
from diffproxy.search.history import records_to_json
from graph_standins import standin_loader

TINY = dataclasses.replace(get_preset("fast"), res=32, scales=(32,), stage1_steps=3, stage2_steps=4,
                           stage3_steps=3, init_samples=6, init_batch=4, checkpoint_every=2, polish_sweeps=1,
                           polish_floats=3, polish_joint=(64, 1), hybrid_joint=(64, 1), hybrid_floats=3,
                           hybrid_scan_sweeps=1, hybrid_local_radius=1, hybrid_local_sweeps=1)


@pytest.fixture(scope="module")
def target_png(tmp_path_factory):
    g = load_graph("red_brick")
    g.set_params("bricks", {"bricks_x": 6, "bricks_y": 16})
    img = torch.zeros(1, 3, 32, 32)
    prob = Problem(g, img, TINY, load_backbone("auto"))
    with torch.no_grad():
        render = prob.render()[0].permute(1, 2, 0).numpy()
    path = tmp_path_factory.mktemp("target") / "target.png"
    Image.fromarray((render * 255).round().astype(np.uint8)).save(path)
    return path


def test_ours_runs_three_stages_and_writes_everything(tmp_path, target_png, backbone):
    out = tmp_path / "run"
    preset = dataclasses.replace(TINY, hybrid_search_res=16)   # below res: each placement's best re-scored at 32²
    r = run("red_brick", target_png, preset=preset, method="ours", out_dir=out, backbone=backbone,
            proxy_loader=standin_loader(32), progress=False)
    assert list(r.stages) == ["stage1", "init_search", "stage2", "polish", "carry", "stage3"]
    assert r.stages["init_search"].samples == TINY.init_samples
    search = r.stages["init_search"]     # the start re-scored with them: never worse at 32² either
    assert search.confirmed >= TINY.init_confirm * search.placements and search.best_loss <= search.initial_loss
    rescanned = {(q["rotate"], q["repeat"]): q["full_loss"] for q in search.rescanned}  # the leading
    assert len(rescanned) == TINY.hybrid_placement_rescan == 4   # placements, each after its count scan:
    kept = (search.placement["rotate"], search.placement["repeat"])   # the lowest at full resolution kept
    assert rescanned[kept] == min(rescanned.values())
    carry = r.stages["carry"]        # the kept placement's sample at least is carried through Stage II and
    assert {"rotate": kept[0], "repeat": kept[1], "start": "sample"} in search.carried   # the polish;
    lowest = min(carry.carried, key=lambda f: f["loss"])   # the lowest polish result goes on to Stage III
    assert carry.carried[0]["start"] == "scanned" and len(carry.carried) == len(search.carried) + 1
    assert carry.best_loss == lowest["loss"] and r.graph.placement("bricks").to_json() == carry.placement == {
        "rotate": lowest["rotate"], "repeat": lowest["repeat"]}
    assert not list((out / "checkpoints").glob("carry*"))   # the carried Stage IIs' checkpoints removed
    stage2 = r.stages["stage2"]      # the best loss is the lowest step's, the first the start's
    assert len(stage2.history) == TINY.stage2_steps + 1 and stage2.initial_loss == stage2.history[0].loss
    assert stage2.best_loss == min(h.loss for h in stage2.history)
    assert {h.kind for h in stage2.history} == {"proxy"}                # rendered through the proxies
    assert {h.kind for h in r.stages["stage1"].history} == {"real"}
    polish = r.stages["polish"]
    wide = polish.wide               # the hybrid polish's wide scans: the best start's loss kept
    assert wide["best_loss"] == min(wide["start_losses"])
    assert len(wide["start_losses"]) == 4  # from Stage II's result and Stage I's state, joint and single
    # then its local scan, best so far, from the lowest of the wide result and the starts: TINY's res is
    # below hybrid_scan_res, so both score one loss and the local scan starts at the wide scan's best
    totals = [h.loss for h in polish.history]
    assert totals == sorted(totals, reverse=True) and totals[-1] == polish.best_loss
    assert polish.initial_loss == pytest.approx(wide["best_loss"], rel=1e-4)
    assert isinstance(r.final_params["bricks"]["bricks_x"], int)
    for f in ("graph.json", "report.html", "loss_history.csv", "result.json", "timings.json", "loss_curves.png",
              "renders/target.png", "renders/initial.png", "renders/stage2.png", "renders/final_tiled.png",
              "material/basecolor.png", "material/height.png", "material/material.mtlx"):
        assert (out / f).is_file(), f
    reloaded = load_graph(out / "graph.json")
    assert reloaded.params("bricks") == r.graph.params("bricks")
    html = (out / "report.html").read_text()
    assert "after Stage II" in html and r.backbone in html
    assert "src='renders/" not in html and html.count("src='data:image/png;base64,") >= 10  # self-contained
    for linked in ("graph.json", "material/material.mtlx", "material/material.gltf", "renders/stage2.png"):
        assert f"href='{linked}'" in html and (out / linked).is_file()
    assert "<th colspan='3'>bricks (brick)</th>" in html and "class='warning'" in html  # a stand-in backbone
    assert not (out / "material" / "normal_opengl.png").exists()     # normal.png is OpenGL already
    assert not list(out.glob("checkpoints/*.safetensors"))      # completed stages clean up


def test_folder_with_a_run_is_refused_and_resume_skips_done_stages(tmp_path, target_png, backbone):
    out = tmp_path / "run"
    kw = dict(preset=TINY, method="match", out_dir=out, backbone=backbone, progress=False)
    first = run("red_brick", target_png, **kw)
    with pytest.raises(DiffproxyError, match="already holds a run"):
        run("red_brick", target_png, **kw)
    again = run("red_brick", target_png, resume=True, **kw)
    assert again.final_params == first.final_params
    with pytest.raises(DiffproxyError, match="different run"):
        run("red_brick", target_png, **{**kw, "method": "grid"}, resume=True)
    run("red_brick", target_png, **kw, force=True, normal_convention="directx")
    assert (out / "material" / "normal_opengl.png").is_file()        # glTF's copy of a DirectX normal.png


def test_match_moves_only_filters(target_png, backbone):
    r = run("red_brick", target_png, preset=TINY, method="match", backbone=backbone, progress=False)
    assert r.final_params["bricks"] == r.initial_params["bricks"]
    assert r.final_loss["style"] <= r.initial_loss["style"] + 1e-6
    assert r.final_params["brick_color"] != r.initial_params["brick_color"]


def test_cmaes_and_grid_baselines_run(target_png, backbone):
    r = run("red_brick", target_png, preset=TINY, method="cmaes", backbone=backbone,
            time_budget=2.0, progress=False)
    cmaes = r.stages["cmaes"]
    assert cmaes.evaluations > 0
    # the best point is the one written back: the final graph scores the stage's best loss
    final = r.final_loss["feature"] + TINY.style_weight * r.final_loss["style"] + TINY.colour_weight * r.final_loss["colour"]
    assert final == pytest.approx(cmaes.best_loss, rel=1e-4)
    g = run("red_brick", target_png, preset=TINY, method="grid", backbone=backbone, progress=False)
    assert list(g.stages) == ["stage1", "grid", "stage3"]
    assert g.stages["grid"].best_loss < g.stages["grid"].initial_loss   # the defaults' 4×12 bricks are not the target's 6×16


def test_integer_polish_corrects_counts_a_little_off(backbone):
    from diffproxy.optimize.scan import coordinate_scan

    truth = load_graph("red_brick")
    truth.set_params("bricks", {"bricks_x": 6, "bricks_y": 16})
    preset = dataclasses.replace(TINY, res=64, scales=(64,))
    target = Problem(truth, torch.zeros(1, 3, 64, 64), preset, backbone).render()
    start = load_graph("red_brick")
    start.set_params("bricks", {"bricks_x": 5, "bricks_y": 18})
    problem = Problem(start, target, preset, backbone)
    theta = problem.evaluator.parameters()
    found = coordinate_scan(problem, theta, radius=2, floats=0, sweeps=3)
    assert found.best_loss < found.initial_loss
    assert (start.params("bricks")["bricks_x"], start.params("bricks")["bricks_y"]) == (6, 16)
    off = coordinate_scan(problem, problem.evaluator.parameters(), radius=1, floats=0, sweeps=2)
    assert off.best_loss == off.initial_loss and off.sweeps == 1   # at the optimum: one sweep, no move


def test_a_scan_renders_each_point_once_and_scans_sharing_a_memo_render_none_twice(backbone, monkeypatch):
    from diffproxy.optimize.scan import coordinate_scan

    truth = load_graph("red_brick")
    truth.set_params("bricks", {"bricks_x": 6, "bricks_y": 16})
    target = Problem(truth, torch.zeros(1, 3, 32, 32), TINY, backbone).render()
    start = load_graph("red_brick")
    start.set_params("bricks", {"bricks_x": 5, "bricks_y": 17})
    problem = Problem(start, target, TINY, backbone)
    rendered = []
    objective = problem.objective
    monkeypatch.setattr(problem, "objective", lambda theta, *a: rendered.append(theta.theta_g.clone()) or
                        objective(theta, *a))
    memo = {}
    first = coordinate_scan(problem, problem.evaluator.parameters(), radius=1, floats=0, sweeps=3, memo=memo)
    rows = torch.cat(rendered)
    assert len(rows) == len(memo) == len(torch.unique(rows, dim=0))        # no point rendered twice …
    assert first.sweeps == 2 and len(rows) < 1 + first.sweeps * 2 * 3      # … though the sweeps score more
    assert (start.params("bricks")["bricks_x"], start.params("bricks")["bricks_y"]) == (6, 16)
    start.set_params("bricks", {"bricks_x": 5, "bricks_y": 17})
    again = coordinate_scan(problem, problem.evaluator.parameters(), radius=1, floats=0, sweeps=3, memo=memo)
    assert len(torch.cat(rendered)) == len(rows) and again.best_loss == first.best_loss   # all from the memo


def test_the_polish_can_score_at_a_coarser_resolution(backbone):

    truth = load_graph("red_brick")
    problem = Problem(truth, torch.zeros(1, 3, 32, 32), TINY, backbone)
    target = problem.render()
    problem = Problem(load_graph("red_brick"), target, TINY, backbone)
    assert problem.loss_at(None) == (problem.loss, 32) and problem.loss_at(64)[1] == 32
    coarse, res = problem.loss_at(16)
    assert res == 16 and coarse.target.shape == (1, 3, 16, 16) and problem.loss_at(16)[0] is coarse
    theta = problem.evaluator.parameters()
    wrong = theta.replace(theta_g=torch.stack([theta.theta_g, theta.theta_g.clone().fill_(0.9)]))
    full, small = problem.objective(wrong), problem.objective(wrong, 16)
    assert full[0] < 1e-3 and full[1] > full[0] and small[1] > 2 * small[0]   # both rank the truth first


def test_a_supersampled_render_is_the_area_average_of_the_finer_render(backbone):
    from diffproxy.optimize.problem import Problem

    g = load_graph("red_brick")
    g.set_all_modes("real")
    plain = Problem(g, torch.zeros(1, 3, 16, 16), dataclasses.replace(TINY, res=16, scales=(16,), supersample=1),
                    backbone)
    fine = Problem(g, torch.zeros(1, 3, 16, 16), dataclasses.replace(TINY, res=16, scales=(16,), supersample=2),
                   backbone)
    with torch.no_grad():
        finer = plain.render(res=32)
        assert fine.render().shape == (1, 3, 16, 16)
        assert torch.allclose(fine.render(), torch.nn.functional.avg_pool2d(finer, 2), atol=1e-6)
        assert not torch.allclose(fine.render(), plain.render(), atol=1e-3)   # the white-noise speckle averages
        assert fine.render(res=8).shape == (1, 3, 8, 8)                       # scans at a coarser res too
        coarse = plain.render_scored_at(None, 4, True, drawn_at=8)           # drawn at 8², scored at 4²
        assert torch.allclose(coarse, torch.nn.functional.avg_pool2d(plain.render(res=8), 2), atol=1e-6)
        assert not torch.allclose(coarse, plain.render_scored_at(None, 4, True), atol=1e-3)    # not from 16²
    theta = fine.evaluator.parameters()
    theta.theta_f.requires_grad_(True)
    fine.render(theta).mean().backward()
    assert theta.theta_f.grad.abs().sum() > 0


@pytest.mark.parametrize("bad", [0, 1.5, True])
def test_a_bad_supersample_is_one_clear_error(bad):
    with pytest.raises(DiffproxyError, match=f"preset 'fast': supersample must be a whole number ≥ 1, not {bad!r}"):
        dataclasses.replace(TINY, supersample=bad)


@pytest.mark.parametrize("setting", ["init_confirm", "placement_rescan", "hybrid_placement_rescan"])
@pytest.mark.parametrize("bad", [-1, 2.5, True])
def test_a_bad_placement_count_is_one_clear_error(setting, bad):
    with pytest.raises(DiffproxyError, match=f"preset 'fast': {setting} must be a whole number ≥ 0, not {bad!r}"):
        dataclasses.replace(TINY, **{setting: bad})


def test_polish_restart_keeps_the_better_start(backbone):
    from diffproxy.optimize.scan import best_of_starts

    starts = [load_graph("red_brick") for _ in range(2)]
    starts[0].set_params("bricks", {"bricks_x": 5})
    starts[1].set_params("bricks", {"bricks_x": 6})
    problem = Problem(load_graph("red_brick"), torch.zeros(1, 3, 32, 32), TINY, backbone)

    def search(_theta):   # a stand-in search that only scores where it starts: 6 columns is the optimum
        loss = float(abs(problem.graph.params("bricks")["bricks_x"] - 6))
        return StageSummary(best_loss=loss, initial_loss=loss, seconds=0.5,
                            history=[HistoryRecord(0, 0.0, loss + 1), HistoryRecord(1, 0.5, loss)])

    out = best_of_starts(problem, [(start, search) for start in starts])
    assert problem.graph.params("bricks")["bricks_x"] == 6
    assert out.best_start == 1 and out.start_losses == [1.0, 0.0] and out.best_loss == 0.0
    assert [h.loss for h in out.history] == [2.0, 1.0, 1.0, 0.0]     # best so far over both starts
    assert [h.step for h in out.history] == [0, 1, 2, 3] and out.seconds == 1.0


def test_ours_without_proxies_names_the_node_and_suggests_match(target_png, backbone):
    def missing(name):
        raise DiffproxyError(f"no shipped proxy '{name}'")

    with pytest.raises(DiffproxyError, match="bricks.*match"):
        run("red_brick", target_png, preset=TINY, method="ours", backbone=backbone,
            proxy_loader=missing, progress=False)


def test_a_bad_normal_convention_is_refused_before_the_run(tmp_path, target_png, backbone):
    with pytest.raises(DiffproxyError, match="normal convention 'sideways'"):
        run("red_brick", target_png, preset=TINY, method="match", backbone=backbone,
            out_dir=tmp_path / "run", progress=False, normal_convention="sideways")
    assert not (tmp_path / "run").exists()


def _quadratic():
    x = torch.tensor([0.9, 0.1], requires_grad=True)
    target = torch.tensor([0.3, 0.6])
    return x, (lambda: {"total": ((x - target) ** 2).sum()}), (lambda: x.clamp_(0, 1))


def test_stage_resume_matches_uninterrupted_run(tmp_path):
    x, loss, proj = _quadratic()
    run_adam("s", [x], loss, proj, steps=10, lr=0.05, kind="real")
    y, loss_y, proj_y = _quadratic()
    ckpt = tmp_path / "c.safetensors"
    calls = {"n": 0}

    def interrupting():
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt
        return loss_y()

    with pytest.raises(KeyboardInterrupt):
        run_adam("s", [y], interrupting, proj_y, steps=10, lr=0.05, checkpoint=FileStore(ckpt, 2),
                 kind="real")
    assert ckpt.exists()
    z, loss_z, proj_z = _quadratic()
    run_adam("s", [z], loss_z, proj_z, steps=10, lr=0.05, checkpoint=FileStore(ckpt, 2), kind="real")
    torch.testing.assert_close(z, x)


def test_nan_stops_the_stage_and_keeps_the_best(tmp_path):
    x, loss, proj = _quadratic()
    calls = {"n": 0}

    def flaky():
        calls["n"] += 1
        out = loss()
        return {"total": out["total"] * (math.nan if calls["n"] > 4 else 1.0)}

    r = run_adam("s", [x], flaky, proj, steps=20, lr=0.05, kind="real")
    assert r.stopped == "nan" and math.isfinite(r.best_loss)
    assert torch.isfinite(x).all()


def test_a_nan_gradient_step_is_skipped_reported_and_never_reaches_adam():
    x, loss, proj = _quadratic()
    clean, loss_clean, proj_clean = _quadratic()
    calls = {"n": 0}

    def poisoned():
        calls["n"] += 1
        out = loss()["total"]
        if calls["n"] == 3:                       # one NaN gradient, the loss itself stays finite
            out = out + _nan_grad(x)
        return {"total": out}

    r = run_adam("s", [x], poisoned, proj, steps=12, lr=0.05, kind="real")
    assert r.skipped == [2] and r.stopped == "" and r.steps_run == 12
    assert torch.isfinite(x).all()
    # the skipped step changed nothing: the run is the clean one, one step behind
    run_adam("s", [clean], loss_clean, proj_clean, steps=11, lr=0.05, kind="real")
    torch.testing.assert_close(x, clean)


def _nan_grad(x: torch.Tensor) -> torch.Tensor:
    """Zero in value, NaN in gradient (sqrt at 0 has an infinite slope; times 0 gives NaN)."""
    return torch.sqrt((x - x.detach()).sum().abs()) * 0.0


def test_report_notes_the_skipped_nan_steps():
    assert StageSummary(nan_steps=[2, 5]).note == "2 NaN/Inf step(s) skipped: [2, 5]"
    assert StageSummary(stopped="nan", nan_steps=[7, 8, 9]).note == "nan; 3 NaN/Inf step(s) skipped: [7, 8, 9]"
    assert StageSummary(skipped=True).note == "skipped" and StageSummary(skipped=False, nan_steps=[]).note == ""


def test_stage_summaries_round_trip_through_the_run_folder_json():
    polish = StageSummary(best_loss=0.5, initial_loss=1.0, steps=3, seconds=2.0, sweeps=2, start_losses=[0.5, 0.7],
                          best_start=0, history=[HistoryRecord(0, 0.0, 1.0, 1.0, terms={"feature": 0.5})])
    doc = json.loads(json.dumps({"stage": "polish", **polish.to_json()}))
    assert StageSummary.from_json(doc) == polish
    assert set(doc) == {"stage", "best_loss", "initial_loss", "steps", "seconds", "stopped", "history", "sweeps",
                        "start_losses", "best_start"}          # the extras of other kinds of stage are not written
    assert "history" not in polish.without_history() and polish.without_history()["sweeps"] == 2


def test_stage_takes_one_learning_rate_per_leaf():
    a = torch.tensor([0.9], requires_grad=True)
    b = torch.tensor([0.9], requires_grad=True)
    run_adam("s", [a, b], lambda: {"total": (a - 0.2).square().sum() + (b - 0.2).square().sum()},
              lambda: None, steps=5, lr=[0.05, 0.0], kind="real")
    assert a.item() < 0.9 - 0.1 and b.item() == pytest.approx(0.9)


def test_targets_of_every_kind(tmp_path):
    rgba = tmp_path / "rgba.png"
    Image.fromarray(np.full((40, 60, 4), 200, np.uint8)).save(rgba)
    t = load_target(rgba, 32)
    assert t.image.shape == (1, 3, 32, 32) and any("centre-cropped" in n for n in t.notices)
    g16 = tmp_path / "g16.png"
    Image.fromarray(np.full((64, 64), 40000, np.uint16)).save(g16)
    assert load_target(g16, 32).image.mean() == pytest.approx(40000 / 65535, abs=0.01)
    with pytest.raises(ImageError, match="much smaller"):
        load_target(rgba, 256)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(ImageError, match="bad.png"):
        load_target(bad, 32)


def test_svbrdf_folder_target_is_rendered(tmp_path):
    Image.fromarray(np.full((32, 32, 3), 128, np.uint8)).save(tmp_path / "basecolor.png")
    Image.fromarray(np.full((32, 32), 100, np.uint8)).save(tmp_path / "roughness.png")
    t = load_target(tmp_path, 32)
    assert t.image.shape == (1, 3, 32, 32) and set(t.maps) == {"basecolor", "roughness"}
    assert 0.0 < float(t.image.mean()) < 1.0
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ImageError, match="basecolor"):
        load_target(empty, 32)


def test_cli_no_polish_turns_the_polish_off(monkeypatch, tmp_path, capsys):
    import diffproxy.optimize as optimize_pkg
    from diffproxy import cli

    seen = {}

    def fake_run(graph, target, preset, **kw):
        seen["preset"], seen["normal_convention"] = preset, kw["normal_convention"]
        raise DiffproxyError("stopped by the test")

    monkeypatch.setattr(optimize_pkg, "run", fake_run)
    assert cli.main(["optimize", "red_brick", "x.png", "-o", str(tmp_path), "--preset", "quick",
                     "--no-polish"]) == 2
    assert seen["preset"].polish_radius == 0 and seen["preset"].name == "quick"
    assert "stopped by the test" in capsys.readouterr().err
    cli.main(["optimize", "red_brick", "x.png", "-o", str(tmp_path)])
    assert seen["preset"].polish_radius is None   # default: the whole artist range of each count
    assert seen["normal_convention"] == "opengl"
    cli.main(["optimize", "red_brick", "x.png", "-o", str(tmp_path), "--normal-convention", "directx"])
    assert seen["normal_convention"] == "directx"


class Killed(BaseException):
    """What SIGKILL leaves behind: no handler runs, so only the periodic checkpoints are on disk."""


def _count_renders(monkeypatch, stop_at=None, error=KeyboardInterrupt):
    """Count `Problem.render` calls; raise `error` at call `stop_at`."""

    real, calls = Problem.render, {"n": 0}

    def render(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == stop_at:
            raise error
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Problem, "render", render)
    return calls


RESUME = dataclasses.replace(TINY, init_samples=4, polish_radius=0, grid_values=3, grid_sweeps=1)


@pytest.mark.parametrize("method, error", [("ours", Killed), ("match", KeyboardInterrupt), ("match", Killed),
                                           ("grid", KeyboardInterrupt)], ids=["ours-SIGKILL", "match-SIGINT",
                                                                              "match-SIGKILL", "grid-SIGINT"])
def test_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path, target_png, backbone, monkeypatch, method,
                                                             error):
    kw = dict(preset=RESUME, method=method, backbone=backbone, progress=False, proxy_loader=standin_loader(32))
    calls = _count_renders(monkeypatch)
    whole = run("red_brick", target_png, **kw)
    with monkeypatch.context() as m:
        _count_renders(m, stop_at=calls["n"] // 2, error=error)
        with pytest.raises(error):
            run("red_brick", target_png, out_dir=tmp_path / "cut", **kw)
    assert json.loads((tmp_path / "cut" / "run.json").read_text())["key"]["method"] == method
    resumed = run("red_brick", target_png, out_dir=tmp_path / "cut", resume=True, **kw)
    assert resumed.final_params == whole.final_params and resumed.status == "complete"


@pytest.mark.parametrize("error", [KeyboardInterrupt, Killed], ids=["SIGINT", "SIGKILL"])
def test_interrupted_cmaes_resumes_its_strategy(tmp_path, target_png, backbone, monkeypatch, error):
    from diffproxy.optimize import methods

    monkeypatch.setattr(methods, "CMA_SAVE_SECONDS", 0.0)
    now = [0.0]

    def ticking() -> float:              # the stage's clock: 0.1 s per reading, whatever the load
        now[0] += 0.1
        return now[0]

    monkeypatch.setattr(methods, "time", SimpleNamespace(perf_counter=ticking))
    kw = dict(preset=TINY, method="cmaes", backbone=backbone, progress=False, time_budget=5.0)
    out = tmp_path / "run"
    real, calls = Problem.objective, {"n": 0}

    def objective(*args, **kwargs):      # one call per generation: the third is interrupted
        calls["n"] += 1
        if calls["n"] == 3:
            raise error
        return real(*args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(Problem, "objective", objective)
        with pytest.raises(error):
            run("red_brick", target_png, out_dir=out, **kw)
    saved = json.loads((out / "run.json").read_text())["cmaes_progress"]
    assert len(saved["cma"]["told"]) == len(saved["history"]) == 2
    r = run("red_brick", target_png, out_dir=out, resume=True, **kw)
    stage = r.stages["cmaes"]
    assert records_to_json(stage.history[:2]) == saved["history"] and stage.steps > 2 and stage.seconds >= 5.0
    assert stage.best_loss <= saved["best_f"]


def test_changed_target_refuses_resume(tmp_path, target_png, backbone):
    target = tmp_path / "target.png"
    target.write_bytes(target_png.read_bytes())
    kw = dict(preset=TINY, method="match", out_dir=tmp_path / "run", backbone=backbone, progress=False)
    run("red_brick", target, **kw)
    with Image.open(target) as im:
        flipped = np.asarray(im)[::-1].copy()
    Image.fromarray(flipped).save(target)                     # same path, other content
    with pytest.raises(DiffproxyError, match="target's content changed"):
        run("red_brick", target, resume=True, **kw)
    moved = tmp_path / "moved.png"
    moved.write_bytes(target_png.read_bytes())                # the original content elsewhere: resumes
    assert run("red_brick", moved, resume=True, **kw).status == "complete"


def test_a_start_that_fails_leaves_nothing_that_blocks_the_folder(tmp_path, target_png, backbone):
    def no_proxies(name):
        raise DiffproxyError(f"no proxy for '{name}'")

    out = tmp_path / "run"
    with pytest.raises(DiffproxyError, match="no proxy"):
        run("red_brick", target_png, preset=TINY, method="ours", out_dir=out, backbone=backbone,
            progress=False, proxy_loader=no_proxies)
    assert not out.exists()
    run("red_brick", target_png, preset=TINY, method="match", out_dir=out, backbone=backbone,
        progress=False)


@pytest.mark.parametrize("budget", [-5.0, 0.0, math.nan, math.inf])
def test_time_budget_must_be_positive_and_finite(target_png, backbone, budget):
    with pytest.raises(DiffproxyError, match="positive, finite"):
        run("red_brick", target_png, preset=TINY, method="cmaes", backbone=backbone,
            time_budget=budget, progress=False)


# A hybrid run small enough to run three times in a test: two placements rescanned, counts one at a time.
RESCAN = dataclasses.replace(TINY, res=16, scales=(16,), hybrid_placement_rescan=2, init_samples=2, stage1_steps=1,
                             stage3_steps=1, hybrid_joint=(1,), hybrid_floats=0, polish_restart=False)


def _count_scans(monkeypatch, scans: list, stop_at: int | None = None) -> None:
    """Record the placement of every `best_of_starts` search the methods run; Ctrl-C at search `stop_at`."""
    from diffproxy.optimize import methods
    from diffproxy.optimize.scan import best_of_starts

    def counted(problem, starts):
        scans.append(problem.graph.placement("bricks"))
        if len(scans) == stop_at:
            raise KeyboardInterrupt
        return best_of_starts(problem, starts)

    monkeypatch.setattr(methods, "best_of_starts", counted)


def _edited_copy(run_dir, dest, field: str, key: str) -> None:
    """A copy of the interrupted run folder `run_dir` whose run.json lacks `key` in `field`'s first entry."""
    shutil.copytree(run_dir, dest)
    (dest / ".diffproxy.lock").unlink(missing_ok=True)
    state = json.loads((dest / "run.json").read_text())
    del state[field][0][key]
    (dest / "run.json").write_text(json.dumps(state))


def test_a_run_interrupted_in_its_placement_rescan_resumes_after_the_placements_it_finished(
        tmp_path, target_png, backbone, monkeypatch):
    from diffproxy.optimize import methods

    preset = dataclasses.replace(RESCAN, hybrid_carry_margin=0.0)
    kw = dict(preset=preset, method="exact", backbone=backbone, progress=False)
    scans = []
    _count_scans(monkeypatch, scans)
    whole = run("red_brick", target_png, **kw)
    assert len(scans) == preset.hybrid_placement_rescan + 1        # one scan per placement, then the polish's
    scans.clear()
    with monkeypatch.context() as m:                               # Ctrl-C in the second placement's scan
        _count_scans(m, scans, stop_at=2)
        with pytest.raises(KeyboardInterrupt):
            run("red_brick", target_png, out_dir=tmp_path / "cut", **kw)
    state = json.loads((tmp_path / "cut" / "run.json").read_text())
    assert [s["stage"] for s in state["completed"]] == ["stage1"] and len(state[methods.RESCAN_STATE]) == 1
    _edited_copy(tmp_path / "cut", tmp_path / "edited", methods.RESCAN_STATE, "full_loss")
    with pytest.raises(CheckpointError, match="run.json .*'full_loss'.*--force"):   # an edited result: one line
        run("red_brick", target_png, out_dir=tmp_path / "edited", resume=True, **kw)
    first = scans[0]
    scans.clear()
    resumed = run("red_brick", target_png, out_dir=tmp_path / "cut", resume=True, **kw)
    assert first not in scans[:-1] and len(scans) == preset.hybrid_placement_rescan  # the finished one not again
    assert resumed.final_params == whole.final_params and resumed.final_loss == whole.final_loss
    assert resumed.stages["init_search"].rescanned == whole.stages["init_search"].rescanned
    assert resumed.graph.to_json() == whole.graph.to_json()        # the placement kept too


def test_near_tied_placements_are_finished_the_lowest_kept_and_an_interrupted_carry_resumes(
        tmp_path, target_png, backbone, monkeypatch):
    from diffproxy.optimize import methods

    preset = dataclasses.replace(RESCAN, hybrid_carry_margin=10.0)   # every rescanned placement is a near tie
    kw = dict(preset=preset, method="exact", backbone=backbone, progress=False)
    scans = []
    _count_scans(monkeypatch, scans)
    whole = run("red_brick", target_png, **kw)
    carried = whole.stages["init_search"].carried    # both placements from both starts, less the kept result
    assert len(carried) == 3 and len(scans) == 2 + 1 + 3   # the rescan's scans, the polish's, one per carried
    finished = whole.stages["carry"].carried
    assert [f["start"] for f in finished] == ["scanned", *[c["start"] for c in carried]]
    lowest = min(finished, key=lambda f: f["loss"])
    assert whole.stages["carry"].best_loss == lowest["loss"]
    assert whole.graph.placements_json()["bricks"] == whole.stages["carry"].placement == {
        "rotate": lowest["rotate"], "repeat": lowest["repeat"]}
    scans.clear()
    with monkeypatch.context() as m:                     # Ctrl-C in the second carried start's polish
        _count_scans(m, scans, stop_at=5)
        with pytest.raises(KeyboardInterrupt):
            run("red_brick", target_png, out_dir=tmp_path / "cut", **kw)
    state = json.loads((tmp_path / "cut" / "run.json").read_text())
    assert len(state[methods.CARRY_STATE]) == 1
    _edited_copy(tmp_path / "cut", tmp_path / "edited", methods.CARRY_STATE, "start")
    with pytest.raises(CheckpointError, match="run.json .*carried start.*--force"):
        run("red_brick", target_png, out_dir=tmp_path / "edited", resume=True, **kw)
    scans.clear()
    resumed = run("red_brick", target_png, out_dir=tmp_path / "cut", resume=True, **kw)
    assert len(scans) == 2                               # the two carried starts left; nothing else again
    assert resumed.final_params == whole.final_params and resumed.final_loss == whole.final_loss
    assert resumed.stages["carry"].carried == finished and resumed.graph.to_json() == whole.graph.to_json()


def test_a_run_killed_in_a_carried_stage2_resumes_from_its_checkpoint_to_the_uninterrupted_result(
        tmp_path, target_png, backbone, monkeypatch):
    from diffproxy.optimize import methods

    preset = dataclasses.replace(RESCAN, hybrid_carry_margin=1e-9)   # the kept placement's sample carried
    kw = dict(preset=preset, method="ours", backbone=backbone, progress=False, proxy_loader=standin_loader(16))
    whole = run("red_brick", target_png, **kw)
    out = tmp_path / "cut"
    saved = out / "checkpoints" / "carry1_stage2.safetensors"
    real = Problem.render

    def render(self, *args, **kwargs):   # killed at the first render after the carried Stage II's first checkpoint
        if saved.exists():
            raise Killed
        return real(self, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(Problem, "render", render)
        with pytest.raises(Killed):
            run("red_brick", target_png, out_dir=out, **kw)
    state = json.loads((out / "run.json").read_text())
    assert saved.exists() and methods.CARRY_STATE not in state   # inside the first carried start's Stage II
    assert [s["stage"] for s in state["completed"]] == ["stage1", "init_search", "stage2", "polish"]
    resumed = run("red_brick", target_png, out_dir=out, resume=True, **kw)
    assert resumed.final_params == whole.final_params and resumed.final_loss == whole.final_loss
    assert resumed.stages["carry"].carried == whole.stages["carry"].carried
    assert resumed.graph.to_json() == whole.graph.to_json() and not saved.exists()
