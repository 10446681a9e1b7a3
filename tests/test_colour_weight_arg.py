"""`--colour-weight` on `optimize`, `demo` and `batch`: it replaces the preset's γ, bad values are one
clear line, and a run folder's key records it so that resume sees it."""

import dataclasses
import math

import numpy as np
import pytest
from PIL import Image

import diffproxy.commands.batch as batch_command
import diffproxy.optimize as optimize_pkg
from diffproxy import cli
from diffproxy.errors import DiffproxyError
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.presets import preset_changes


@pytest.fixture
def seen(monkeypatch):
    """The preset each optimising command would run with (the run itself stopped)."""
    got = {}

    def fake_run(graph, target, preset, **kw):
        got["preset"] = preset
        raise DiffproxyError("stopped by the test")

    def fake_batch(items, all_items, out, method, preset, **kw):
        got["preset"] = preset
        return []

    monkeypatch.setattr(optimize_pkg, "run", fake_run)
    monkeypatch.setattr(batch_command, "run_batch", fake_batch)
    return got


def test_each_command_takes_the_colour_weight(seen, tmp_path):
    photo = tmp_path / "wall.png"
    Image.fromarray(np.full((48, 48, 3), 90, np.uint8)).save(photo)
    cli.main(["optimize", "red_brick", str(photo), "-o", str(tmp_path / "o"), "--preset", "quick",
              "--colour-weight", "0.1"])
    assert seen["preset"].colour_weight == 0.1 and seen["preset"].name == "quick"
    cli.main(["optimize", "red_brick", str(photo), "-o", str(tmp_path / "o")])
    assert seen["preset"].colour_weight == get_preset("fast").colour_weight     # the preset's own
    cli.main(["demo", "-o", str(tmp_path / "d"), "--colour-weight", "0.25"])
    assert seen["preset"].colour_weight == 0.25 and seen["preset"].name == "fast"
    assert cli.main(["batch", str(photo), "-o", str(tmp_path / "b"), "--graphs", "red_brick",
                     "--colour-weight", "0.5"]) == 0
    assert seen["preset"].colour_weight == 0.5


@pytest.mark.parametrize("bad", ["-0.1", "nan", "inf"])
@pytest.mark.parametrize("command", [["optimize", "red_brick", "x.png", "-o", "o"], ["demo"],
                                     ["batch", "x.png", "-o", "o"]])
def test_a_bad_colour_weight_is_one_line_and_exit_2(seen, capsys, command, bad):
    assert cli.main(command + [f"--colour-weight={bad}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "colour weight (--colour-weight) must be a finite number ≥ 0" in err
    assert "preset" not in seen


def test_the_preset_refuses_a_bad_colour_weight():
    for bad in (-1.0, math.nan, math.inf, True, "0.1"):
        with pytest.raises(DiffproxyError, match="colour weight"):
            dataclasses.replace(get_preset("quick"), colour_weight=bad)


def test_preset_changes_name_the_changed_fields_as_json():
    quick = get_preset("quick")
    assert preset_changes(quick) == {}
    changed = dataclasses.replace(quick, colour_weight=0.1, polish_joint=(1,))
    assert preset_changes(changed) == {"colour_weight": 0.1, "polish_joint": [1]}


def test_a_run_with_another_colour_weight_does_not_resume(tmp_path, backbone):
    photo = tmp_path / "wall.png"
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8)).save(photo)
    tiny = dataclasses.replace(get_preset("quick"), res=32, scales=(32,), stage1_steps=1, stage2_steps=1,
                               stage3_steps=1)
    kw = dict(method="match", out_dir=tmp_path / "run", backbone=backbone, progress=False)
    first = run("red_brick", photo, preset=tiny, **kw)
    assert run("red_brick", photo, preset=tiny, resume=True, **kw).final_params == first.final_params
    with pytest.raises(DiffproxyError, match="differs in preset_settings, preset_changes"):
        run("red_brick", photo, preset=dataclasses.replace(tiny, colour_weight=0.1), resume=True, **kw)
