"""The one progress bar across a run's stages: shares planned up front, early stops, resumed runs."""

import pytest

from diffproxy.progress import SILENT, RunProgress


def test_stages_fill_their_planned_shares_and_an_early_stop_jumps_to_the_end(capsys):
    bar = RunProgress(desc="ours")
    bar.plan([("stage1", 10), ("polish", 100), ("stage3", 10)])
    assert bar.position == (0, 120)
    bar.begin("stage1")
    bar.update(4, loss=0.5)
    assert bar.position[0] == 4
    bar.update(50)                            # a stage never runs past its share
    assert bar.position[0] == 10
    bar.end("stage1")
    bar.begin("polish")
    bar.update(30)
    bar.end("polish")                         # converged early: the bar stands at the polish's end
    assert bar.position[0] == 110
    bar.begin("stage3")
    bar.update(10)
    bar.close()
    err = capsys.readouterr().err
    assert "ours stage3" in err and "100%" in err and "loss=0.5000" in err


def test_a_resumed_run_starts_after_its_finished_stages():
    bar = RunProgress()
    bar.plan([("a", 5), ("b", 5)], done=["a"])
    assert bar.position == (5, 10)
    bar.close()


@pytest.mark.parametrize("progress", [SILENT, RunProgress(enabled=False)])
def test_disabled_progress_does_nothing(progress, capsys):
    progress.plan([("a", 5)])
    progress.begin("a")
    progress.update(3, loss=1.0)
    progress.end("a")
    progress.close()
    assert not progress.enabled and progress.position == (0, 0) and capsys.readouterr().err == ""


def test_a_run_shows_one_bar_across_its_stages(tmp_path, capsys):
    import dataclasses
    import warnings

    import numpy as np
    from PIL import Image

    from diffproxy.optimize import get_preset, run
    from diffproxy.perceptual import load_backbone

    tiny = dataclasses.replace(get_preset("quick"), res=32, scales=(32,), stage1_steps=2, stage2_steps=2,
                               stage3_steps=2, grid_sweeps=1, grid_values=3)
    photo = tmp_path / "photo.png"
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (48, 48, 3), dtype=np.uint8)).save(photo)
    with warnings.catch_warnings():              # the offline fallback backbone's notice
        warnings.simplefilter("ignore")
        backbone = load_backbone("auto")
    run("red_brick", photo, preset=tiny, method="grid", backbone=backbone, progress=True)
    err = capsys.readouterr().err
    assert "grid stage1" in err and "grid grid" in err and "grid stage3" in err and "100%" in err
    assert "it/s" not in err                   # no per-stage tqdm bars of their own
