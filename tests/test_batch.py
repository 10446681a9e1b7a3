"""`diffproxy batch`: the item list, shards, per-item resume (a finished item skipped, an interrupted
one continued from its checkpoint), the gallery, and the command's errors."""

import dataclasses
import json

import numpy as np
import pytest
from PIL import Image

from diffproxy import cli, perceptual
from diffproxy.batch import ItemState, batch_items, item_state, parse_shard, run_batch, shard
from diffproxy.batch import gallery
from diffproxy.batch import run as batch_run
from diffproxy.batch.gallery import Gallery
from diffproxy.errors import DiffproxyError
from diffproxy.optimize import PRESETS, get_preset, run
from diffproxy.optimize.outputs import RESULT_FILE, read_result
from diffproxy.optimize.problem import Problem

STEPS = 6
TINY_QUICK = dataclasses.replace(get_preset("quick"), res=32, scales=(32,), stage1_steps=2, stage2_steps=2,
                                 stage3_steps=2, checkpoint_every=2,      # match: 6 steps, 7 evaluations
                                 init_samples=3, init_batch=4, placement_repeats=(1,))


@pytest.fixture
def photos(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for name in ("wall", "floor"):
        Image.fromarray(rng.integers(0, 255, (48, 48, 3), dtype=np.uint8)).save(folder / f"{name}.png")
    (folder / "notes.txt").write_text("not a photo")
    return folder


@pytest.fixture
def tiny_runs(monkeypatch, backbone):
    """Preset 'quick' at 32² and a handful of steps; the backbone built once; style-loss evaluations
    counted, and a Ctrl-C raised at evaluation `stop`."""
    monkeypatch.setitem(PRESETS, "quick", TINY_QUICK)
    monkeypatch.setitem(batch_run.BACKBONES, "cpu", backbone)

    def build_again(*args, **kwargs):
        raise AssertionError("batch built a backbone though BACKBONES held one")

    monkeypatch.setattr(perceptual, "load_backbone", build_again)
    calls = {"n": 0, "stop": np.inf}
    style_loss = Problem.style_loss

    def counted(self, theta):
        if calls["n"] >= calls["stop"]:
            raise KeyboardInterrupt
        calls["n"] += 1
        return style_loss(self, theta)

    monkeypatch.setattr(Problem, "style_loss", counted)
    return calls


def test_items_are_every_photo_graph_pair_and_shards_split_them(photos, tmp_path):
    items = batch_items([photos], ["red_brick", "wood_planks"], tmp_path / "out")
    assert [i.name for i in items] == ["floor--red_brick", "floor--wood_planks", "wall--red_brick",
                                       "wall--wood_planks"]
    assert all(i.folder.parent == tmp_path / "out" for i in items)
    parts = [shard(items, i, 3) for i in range(3)]
    assert sorted(i.name for p in parts for i in p) == sorted(i.name for i in items)
    assert [len(p) for p in parts] == [2, 1, 1] and shard(items, 0, 1) == items
    assert parse_shard("2/5") == (2, 5)
    for bad in ("5/5", "1", "-1/2", "a/b"):
        with pytest.raises(DiffproxyError, match="--shard expects i/n"):
            parse_shard(bad)
    other = tmp_path / "other"
    other.mkdir()
    (other / "wall.png").write_bytes((photos / "wall.png").read_bytes())
    with pytest.raises(DiffproxyError, match="would share the run folder 'wall--red_brick'"):
        batch_items([photos, other], ["red_brick"], tmp_path / "out")
    with pytest.raises(DiffproxyError, match="missing.png' does not exist"):
        batch_items([tmp_path / "missing.png"], ["red_brick"], tmp_path / "out")


def test_two_photo_batch_resumes_an_interrupted_item_and_skips_finished_ones(photos, tmp_path, tiny_runs, monkeypatch,
                                                                             backbone, capsys):
    out = tmp_path / "out"
    items = batch_items([photos], ["red_brick"], out)
    wall = items[1]
    # an earlier session of the wall item, interrupted after 4 of its 7 evaluations
    tiny_runs["stop"] = 4
    with pytest.raises(KeyboardInterrupt):
        run("red_brick", wall.photo, preset="quick", method="match", out_dir=wall.folder, backbone=backbone,
            progress=False)
    assert item_state(wall, "match", "quick", 0) is ItemState.PARTIAL
    assert item_state(items[0], "match", "quick", 0) is ItemState.NEW

    tiny_runs.update(n=0, stop=np.inf)
    assert cli.main(["batch", str(photos), "-o", str(out), "--graphs", "red_brick", "--preset", "quick",
                     "--method", "match", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    states = {o["item"]: o["state"] for o in summary["items"]}
    assert states == {"floor--red_brick": "finished", "wall--red_brick": "resumed"}
    # floor ran all 7 evaluations; wall continued from its checkpoint, saved at step 4 where the
    # interrupt hit (a fresh start would have made 14)
    assert tiny_runs["n"] == (STEPS + 1) + (STEPS + 1 - 4)
    for item in items:
        assert item_state(item, "match", "quick", 0) is ItemState.DONE
        # another colour weight is another run: not skipped (resuming it fails with the run folder's error)
        assert item_state(item, "match", dataclasses.replace(TINY_QUICK, colour_weight=0.1), 0) is ItemState.PARTIAL
        assert json.loads((item.folder / "result.json").read_text())["status"] == "complete"
    with monkeypatch.context() as patch:        # the same preset name with other settings: not this run
        patch.setitem(PRESETS, "quick", dataclasses.replace(TINY_QUICK, polish_radius=0))
        assert item_state(items[0], "match", "quick", 0) is ItemState.PARTIAL
    html = (out / "index.html").read_text()
    assert "2 of 2 items finished" in html
    for item in items:
        assert f"href='{item.name}/report.html'" in html and f"src='{item.name}/renders/final.png'" in html
        assert f"src='{item.name}/renders/target.png'" in html

    tiny_runs["n"] = 0
    assert cli.main(["batch", str(photos), "-o", str(out), "--graphs", "red_brick", "--preset", "quick",
                     "--method", "match", "--quiet"]) == 0
    assert capsys.readouterr().out == "" and tiny_runs["n"] == 0          # both skipped, nothing rendered
    assert cli.main(["batch", str(photos), "-o", str(out), "--graphs", "red_brick", "--preset", "quick",
                     "--method", "match", "--jobs", "2", "--json"]) == 0      # the same through worker processes
    assert [o["state"] for o in json.loads(capsys.readouterr().out)["items"]] == ["skipped", "skipped"]
    # another method in the same folders: a different run, so each item fails with the run folder's error
    assert cli.main(["batch", str(photos), "-o", str(out), "--graphs", "red_brick", "--preset", "quick",
                     "--method", "grid", "--shard", "1/2"]) == 1
    captured = capsys.readouterr()
    assert "item wall--red_brick failed" in captured.err and "different run" in captured.err
    assert "shard 1/2: 1 of 2 items: 0 finished, 0 resumed, 0 skipped, 1 failed" in captured.out


def test_auto_items_rank_the_examples_once_and_keep_their_choice(photos, tmp_path, tiny_runs, monkeypatch, capsys):
    monkeypatch.setattr("diffproxy.graph.example_names", lambda: ["wood_planks", "red_brick"])
    out = tmp_path / "auto"
    args = ["batch", str(photos / "wall.png"), "-o", str(out), "--preset", "quick", "--method", "match", "--json"]
    assert cli.main(args) == 0                                           # --graphs auto is the default
    assert [o["item"] for o in json.loads(capsys.readouterr().out)["items"]] == ["wall--auto"]
    ranking = json.loads((out / "wall--auto.ranking.json").read_text())
    assert [r["name"] for r in ranking["ranking"]] and ranking["candidates"] == ["wood_planks", "red_brick"]
    chosen = json.loads((out / "wall--auto" / "result.json").read_text())
    assert chosen["status"] == "complete" and (out / "wall--auto" / "report.html").is_file()
    assert cli.main(args) == 0                                           # a rerun skips the finished item
    assert [o["state"] for o in json.loads(capsys.readouterr().out)["items"]] == ["skipped"]


def _finish(item, status="complete", seconds=3.0):
    """A result file as a finished run leaves it (the gallery reads nothing else of a run)."""
    item.folder.mkdir(parents=True, exist_ok=True)
    (item.folder / RESULT_FILE).write_text(json.dumps(
        {"status": status, "initial_loss": {"style": 2.0}, "final_loss": {"style": 1.0}, "seconds": seconds,
         "method": "match", "preset": "quick"}))


def test_the_gallery_rereads_only_the_items_whose_result_changed(photos, tmp_path, monkeypatch):
    out = tmp_path / "out"
    items = batch_items([photos], ["red_brick"], out)
    reads = []
    monkeypatch.setattr(gallery, "read_result", lambda folder: reads.append(folder.name) or read_result(folder))
    page = Gallery(out, items)
    assert sorted(reads) == sorted(item.name for item in items)
    reads.clear()
    _finish(items[0])
    html = page.refresh().read_text()
    assert reads == [items[0].name]
    assert "1 of 2 items finished" in html and "style: 2.0000 → 1.0000" in html and html.count("pending") == 1
    reads.clear()
    page.refresh()
    assert reads == []                                                   # nothing changed: nothing read
    _finish(items[0], status="interrupted", seconds=12345.0)             # rewritten: another size
    assert "0 of 2 items finished" in page.refresh().read_text() and reads == [items[0].name]


def test_each_shard_s_gallery_shows_the_other_shard_s_finished_items(photos, tmp_path, monkeypatch):
    out = tmp_path / "out"
    items = batch_items([photos], ["red_brick", "wood_planks"], out)
    mine, theirs = shard(items, 1, 2), shard(items, 0, 2)
    pages = []

    def run_item(item, *args):
        pages.append((out / "index.html").read_text())    # the page as this item starts
        _finish(theirs[len(pages) - 1])                   # meanwhile the other machine finishes one of its own
        _finish(item)
        return batch_run.ItemOutcome(item.name, str(item.photo), item.graph, "finished")

    monkeypatch.setattr(batch_run, "run_item", run_item)
    run_batch(mine, items, out, method="match", preset="quick", progress=False)
    assert "0 of 4 items finished" in pages[0] and "2 of 4 items finished" in pages[1]
    assert "4 of 4 items finished" in (out / "index.html").read_text()


def test_batch_rejects_bad_jobs_and_a_foreign_index(photos, tmp_path, capsys):
    with pytest.raises(DiffproxyError, match="--jobs must be ≥ 1"):
        run_batch([], [], tmp_path / "o", method="match", preset="quick", jobs=0)
    mine = tmp_path / "site"
    mine.mkdir()
    (mine / "index.html").write_text("<html>my page</html>")
    assert cli.main(["batch", str(photos), "-o", str(mine), "--graphs", "red_brick", "--method", "match"]) == 2
    assert "was not written by diffproxy batch" in capsys.readouterr().err
    assert (mine / "index.html").read_text() == "<html>my page</html>" and list(mine.iterdir()) == [mine / "index.html"]


def test_jobs_run_items_in_worker_processes(photos, tmp_path, tiny_runs, capsys):
    out = tmp_path / "out"
    assert cli.main(["batch", str(photos / "wall.png"), str(photos / "floor.png"), "-o", str(out), "--graphs",
                     "red_brick", "--preset", "quick", "--method", "match", "--jobs", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [(o["item"], o["state"]) for o in summary["items"]] == [("wall--red_brick", "finished"),
                                                                   ("floor--red_brick", "finished")]
    assert tiny_runs["n"] == 0                 # every evaluation happened in the workers
    for o in summary["items"]:
        assert json.loads((out / o["item"] / "result.json").read_text())["status"] == "complete"
