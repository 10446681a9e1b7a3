"""Every sub-command over the bad inputs users give: one stderr line, exit status 2, no traceback."""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from diffproxy.cli import main

GRAPH = "red_brick"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("inputs")
    photo = root / "photo.png"
    Image.fromarray(np.full((64, 64, 3), 128, np.uint8)).save(photo)
    mask = root / "mask.png"
    Image.fromarray((np.tile(np.arange(64) >= 32, (64, 1)) * 255).astype(np.uint8)).save(mask)
    deep = root / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    (root / "a_file").write_text("not a folder")
    (root / "a_folder").mkdir()
    return {"photo": str(photo), "mask": str(mask), "deep": str(deep), "file": str(root / "a_file"),
            "dir": str(root / "a_folder"), "out": str(root / "out")}


CASES = {
    "optimize: decompression bomb": (["optimize", GRAPH, "{photo}", "-o", "{out}"], "too large to decode"),
    "fit-mask: decompression bomb": (["fit-mask", "{mask}", "-o", "{out}"], "decompression bomb"),
    "optimize: -o names a file": (["optimize", GRAPH, "{photo}", "-o", "{file}", "--preset", "quick",
                                   "--method", "match"], "is a file; a folder is expected"),
    "fit-mask: -o names a file": (["fit-mask", "{mask}", "-o", "{file}", "--method", "powell"],
                                  "is a file; a folder is expected"),
    "render: -o names a file": (["render", GRAPH, "--res", "16", "-o", "{file}"], "is a file"),
    "render-generator: -o names a folder": (["render-generator", "stripes", "--res", "16", "-o", "{dir}"],
                                            "a file name is expected"),
    "sample: -o names a folder": (["sample", "stripes", "-n", "1", "--res", "16", "-o", "{dir}"],
                                  "a file name is expected"),
    "render-generator: unknown extension": (["render-generator", "stripes", "--res", "16", "-o", "{out}.bmp"],
                                            "unknown image extension '.bmp'"),
    "sample: negative seed": (["sample", "stripes", "-n", "1", "--seed", "-1", "-o", "{out}.png"], "[0, 2^63)"),
    "render-generator: seed -1": (["render-generator", "stripes", "--seed", "-1", "-o", "{out}.png"], "[0, 2^63)"),
    "render-generator: seed 2^64": (["render-generator", "stripes", "--seed", str(2**64), "-o", "{out}.png"],
                                    "[0, 2^63)"),
    "dataset: negative seed": (["dataset", "stripes", "-n", "1", "--seed", "-1", "-o", "{out}"], "[0, 2^63)"),
    "dataset: generator seed 2^64": (["dataset", "stripes", "-n", "1", "--generator-seed", str(2**64), "-o", "{out}"],
                                     "[0, 2^63)"),
    "train: negative seed": (["train", "stripes", "-o", "{out}", "--seed", "-1"], "[0, 2^63)"),
    "optimize: negative time budget": (["optimize", GRAPH, "{photo}", "-o", "{out}", "--method", "cmaes",
                                        "--time-budget", "-5"], "positive, finite"),
    "optimize: NaN time budget": (["optimize", GRAPH, "{photo}", "-o", "{out}", "--method", "cmaes",
                                   "--time-budget", "nan"], "positive, finite"),
    "fit-mask: infinite time budget": (["fit-mask", "{mask}", "-o", "{out}", "--time-budget", "inf"],
                                       "positive, finite"),
    "render: graph nested 100,000 deep": (["render", "{deep}", "-o", "{out}"], "nested too deeply"),
    "optimize: graph nested 100,000 deep": (["optimize", "{deep}", "{photo}", "-o", "{out}"], "nested too deeply"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_gives_one_line_and_exit_2(case, files, capsys, monkeypatch):
    argv, expected = CASES[case]
    if "decompression bomb" in case:
        monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)   # a 64² photo is then a bomb twice over
    code = main([a.format(**files) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(f"diffproxy {argv[0]}: error: ") and expected in err, err


@pytest.mark.parametrize("error, expected", [
    (OSError(28, "No space left on device", "/data/run/graph.json"), "'/data/run/graph.json': No space left on device"),
    (RecursionError("maximum recursion depth exceeded"), "nested too deeply"),
    (Image.DecompressionBombError("Image size (1 pixels) exceeds limit"), "too large to decode safely"),
])
def test_environment_errors_become_one_line(error, expected, capsys, monkeypatch):
    from diffproxy.commands import generators

    def fail(args):
        raise error

    monkeypatch.setattr(generators, "run", fail)
    assert main(["generators"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("diffproxy generators: error: ") and expected in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


DEVICE_CASES = {
    "optimize: --device cuda without CUDA": ["optimize", GRAPH, "{photo}", "-o", "{out}", "--device", "cuda"],
    "fit-mask: unknown device": ["fit-mask", "{mask}", "-o", "{out}", "--device", "abacus"],
    "render: unknown device": ["render", GRAPH, "-o", "{out}", "--device", "cuda:x"],
    "demo: --device cuda without CUDA": ["demo", "-o", "{out}", "--device", "cuda"],
}


@pytest.mark.parametrize("case", list(DEVICE_CASES))
def test_an_unusable_device_is_refused_before_any_work(case, files, capsys):
    """`--device` takes only the devices this machine has (`validation.available_devices`): argparse
    refuses anything else with its usage line and one error line, exit 2, and nothing is written."""
    import torch

    argv = [a.format(**files) for a in DEVICE_CASES[case]]
    if torch.cuda.is_available() and argv[-1] == "cuda":
        pytest.skip("CUDA is present here")
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "Traceback" not in err, err
    assert f"diffproxy {argv[0]}: error: argument --device: invalid choice: '{argv[-1]}'" in err, err
    assert not Path(files["out"]).exists()
