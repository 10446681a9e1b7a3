"""Command-line conventions: bundled example graphs by name, `python -m diffproxy`, `--version`,
help text and defaults on every option, choices built from the registries, `render --param`."""

import argparse
import importlib.metadata
import json
from pathlib import Path

import pytest

from diffproxy import cli
from diffproxy.commands import device_arg
from diffproxy.errors import GraphError
from diffproxy.graph import example_names, load_graph, resolve_graph_path
from diffproxy.graph.examples import EXAMPLES_DIR


def test_a_bundled_graph_name_resolves_and_a_real_path_wins(tmp_path, monkeypatch):
    assert resolve_graph_path("red_brick") == EXAMPLES_DIR / "red_brick.json"
    assert resolve_graph_path("red_brick.json") == EXAMPLES_DIR / "red_brick.json"
    assert load_graph("red_brick").name == "red brick wall"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "red_brick.json").write_text((EXAMPLES_DIR / "wood_planks.json").read_text())
    assert load_graph("red_brick.json").name == "wood planks"      # the user's own file, not the example
    assert resolve_graph_path("sub/red_brick") == Path("sub/red_brick")   # a folder means a path, never an example
    with pytest.raises(GraphError, match="'no_such_graph' does not exist and is no bundled example .*red_brick"):
        load_graph("no_such_graph")


def test_graphs_command_lists_every_example(capsys):
    assert cli.main(["graphs", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert sorted(listed) == example_names() and len(listed) >= 7
    assert listed["red_brick"]["generators"] == ["brick"] and listed["red_brick"]["description"]
    assert cli.main(["graphs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(listed) and lines[0].split()[:2] == ["ceramic_tiles", "tile_brick"]


def _subparsers():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_every_option_has_help_and_shows_its_default():
    missing = []
    for name, p in _subparsers().items():
        formatter = p._get_formatter()
        for action in p._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            text = formatter._get_help_string(action) if action.help else ""
            if not text:
                missing.append(f"{name} {action.dest}: no help")
            elif action.option_strings and action.nargs != 0 and not action.required and "default" not in text:
                missing.append(f"{name} {action.option_strings[0]}: default not shown")
    assert not missing, missing


def test_choices_come_from_the_registries():
    from diffproxy.validation import available_devices
    from diffproxy.maskfit import METHODS as MASK_METHODS
    from diffproxy.optimize import PRESETS
    from diffproxy.optimize.methods import METHODS
    from diffproxy.proxy.presets import PRESETS as PROXY_PRESETS

    def choices(command, option):
        p = _subparsers()[command]
        return tuple(next(a for a in p._actions if option in a.option_strings).choices)

    assert choices("optimize", "--preset") == tuple(PRESETS)
    assert choices("optimize", "--method") == choices("demo", "--method") == tuple(METHODS)
    assert choices("fit-mask", "--method") == tuple(MASK_METHODS)
    assert choices("train", "--preset") == tuple(PROXY_PRESETS)
    for command in ("optimize", "render", "fit-mask", "demo", "train", "proxy-eval"):
        assert choices(command, "--device") == available_devices()
    assert available_devices()[0] == "cpu"


def test_building_the_parser_probes_no_device(monkeypatch, tmp_path):
    probes = []
    monkeypatch.setattr(device_arg, "available_devices", lambda: probes.append(1) or ("cpu",))
    parser = cli.build_parser()
    assert probes == []
    out = str(tmp_path / "r")
    assert parser.parse_args(["render", "red_brick", "-o", out]).device == "cpu" and probes == []  # the default
    assert parser.parse_args(["render", "red_brick", "-o", out, "--device", "cpu"]).device == "cpu" and probes


def test_python_m_and_version(capsys):
    import subprocess
    import sys

    from diffproxy import __version__

    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.strip() == f"diffproxy {__version__}"
    assert __version__ == importlib.metadata.version("diffproxy")
    out = subprocess.run([sys.executable, "-m", "diffproxy", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"diffproxy {__version__}"


def test_render_param_sets_a_node_parameter_and_errors_name_it(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["render", "red_brick", "--param", "bricks.bricks_x=7", "--param", "bricks.gap=0.2",
                     "--res", "16", "--tile", "1", "-o", str(out)]) == 0
    rendered = load_graph(out / "graph.json")
    assert rendered.params("bricks")["bricks_x"] == 7 and rendered.params("bricks")["gap"] == pytest.approx(0.2)
    assert load_graph("red_brick").params("bricks")["bricks_x"] != 7
    capsys.readouterr()
    for item, message in [("bricks_x=7", "expects node.param=value"),
                          ("nowhere.bricks_x=7", "no node 'nowhere'"),
                          ("bricks.nothing=1", "node 'bricks': unknown parameter 'nothing'"),
                          ("bricks.bricks_x=many", "node 'bricks': parameter 'bricks_x': 'many' is not a number"),
                          ("bricks.bricks_x=1000", "node 'bricks', field 'params.bricks_x'")]:
        assert cli.main(["render", "red_brick", "--param", item, "--res", "16", "-o", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, (item, err)
    assert not (tmp_path / "bad").exists()


@pytest.fixture
def tiny_optimize(monkeypatch, tmp_path):
    """Presets 'fast' (the demo's) and 'quick' at 32² with a few steps, the perceptual backbone built once."""
    import dataclasses
    import sys
    import warnings

    import numpy as np
    from PIL import Image

    from diffproxy.optimize import PRESETS, get_preset
    from diffproxy.perceptual import load_backbone

    with warnings.catch_warnings():              # the offline fallback backbone's notice
        warnings.simplefilter("ignore")
        backbone = load_backbone("auto")
    for name in ("fast", "quick"):
        monkeypatch.setitem(PRESETS, name, dataclasses.replace(get_preset(name), res=32, scales=(32,), stage1_steps=2,
                                                              stage2_steps=2, stage3_steps=2))
    monkeypatch.setattr(sys.modules["diffproxy.optimize.run"], "load_backbone", lambda *a, **k: backbone)
    photo = tmp_path / "photo.png"
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (48, 48, 3), dtype=np.uint8)).save(photo)
    return photo


def test_optimize_and_demo_json_and_quiet(tiny_optimize, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["optimize", "red_brick", str(tiny_optimize), "-o", str(out), "--preset", "quick",
                     "--method", "match", "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary == {**json.loads((out / "result.json").read_text()), "out_dir": str(out),
                       "report": str(out / "report.html")}
    assert summary["status"] == "complete" and summary["final_loss"]["feature"] > 0
    assert "match match" in captured.err and "100%" in captured.err          # the one progress bar
    assert cli.main(["optimize", "red_brick", str(tiny_optimize), "-o", str(tmp_path / "q"), "--preset", "quick",
                     "--method", "match", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and "%" not in captured.err
    assert cli.main(["demo", "-o", str(tmp_path / "demo"), "--method", "match", "--quiet", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["preset"] == "fast" and "%" not in captured.err


def test_a_run_changed_by_a_preset_override_does_not_resume_a_plain_one(tiny_optimize, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["optimize", "red_brick", str(tiny_optimize), "-o", str(out), "--preset", "quick", "--method", "match",
            "--quiet"]
    assert cli.main(args) == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert cli.main([*args, "--resume", "--no-polish"]) == 2
    error = capsys.readouterr().err.splitlines()[-1]           # after the target's resize notice
    assert "different run" in error and "preset_settings" in error and "--force" in error
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before     # nothing deleted or changed
    assert cli.main([*args, "--resume"]) == 0                  # the same settings resume


def test_render_json(tmp_path, capsys):
    assert cli.main(["render", "wood_planks", "--res", "16", "--tile", "1", "-o", str(tmp_path / "r"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["graph"] == str(EXAMPLES_DIR / "wood_planks.json")
    assert {"basecolor.png", "material.mtlx", "graph.json"} <= set(summary["files"])
    assert all(Path(p).is_file() for p in summary["files"].values())
    assert cli.main(["render", "wood_planks", "--res", "16", "-o", str(tmp_path / "s"), "--quiet"]) == 0
    assert capsys.readouterr().out == ""


def test_fit_mask_json(monkeypatch, tmp_path, capsys):
    import numpy as np
    from PIL import Image

    import diffproxy.maskfit as maskfit
    from mask_standins import MASK_STRIPES, AnalyticMaskProxy
    from proxy_standins import StandInPerceptual

    real_fit = maskfit.fit_mask
    monkeypatch.setattr(maskfit, "fit_mask", lambda target, **kw: real_fit(
        target, **{**kw, "generator": MASK_STRIPES, "perceptual": StandInPerceptual(), "proxy": AnalyticMaskProxy(16)}))
    mask = tmp_path / "mask.png"
    Image.fromarray((MASK_STRIPES.render({"threshold": 0.4, "count": 3, "horizontal": True}, 32) * 255)
                    .astype(np.uint8)).save(mask)
    out = tmp_path / "fit"
    assert cli.main(["fit-mask", str(mask), "-o", str(out), "--method", "cmaes", "--time-budget", "0.5",
                     "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    saved = json.loads((out / "fit.json").read_text())
    assert {k: summary[k] for k in ("method", "loss", "iou", "params", "evaluations")} == \
        {k: saved[k] for k in ("method", "loss", "iou", "params", "evaluations")}
    assert summary["report"] == str(out / "report.html") and summary["evaluations"] > 0
