"""benchmarks/photos.py's bookkeeping: the structure field, old records without it, --rescore from saved renders."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import photos  # noqa: E402

from diffproxy.images import save_png  # noqa: E402
from diffproxy.judge import colour_delta_e, polar_spectrum_distance, spectrum_distance  # noqa: E402


class _FlatJudge:
    """Stands in for the held-out Gram judge (its backbone is slow to build; rescore only passes it on)."""

    name = "flat"

    def __call__(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return (x - target).abs().mean(dim=(1, 2, 3))


def _record(target: str, method: str, **metrics) -> dict:
    base = {"target": target, "method": method, "base_method": method, "colour_weight": 0.0, "ints_exact": None,
            "colour_de": 1.0, "colour_std_de": 1.0, "spectrum": 0.5, "judge": 0.05, "seconds": 1.0,
            "feature": 0.1, "style": 0.01}
    return {**base, **metrics}


def _run_folder(root: Path) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    target, render = rng.random((32, 32, 3)), rng.random((32, 32, 3)) * 0.5
    save_png(root / "photo_brick" / "target.png", target)
    save_png(root / "photo_brick" / "ours_polish" / "judge_render.png", render)
    (root / "records.jsonl").write_text(json.dumps(_record("photo:brick", "ours_polish")) + "\n")
    return target, render


def test_rescore_recomputes_every_judge_from_the_saved_renders(tmp_path):
    _run_folder(tmp_path)
    before = (tmp_path / "records.jsonl").read_text()
    [rec] = photos.rescore(tmp_path, _FlatJudge())
    assert (tmp_path / "records.jsonl").read_text() == before          # the run's own file is left as it was
    load = [photos.load_image(p, "RGB") for p in (tmp_path / "photo_brick" / "ours_polish" / "judge_render.png",
                                                     tmp_path / "photo_brick" / "target.png")]
    render, target = (torch.from_numpy(a).permute(2, 0, 1)[None] for a in load)
    assert rec["structure"] == pytest.approx(float(polar_spectrum_distance(render, target)[0]))
    assert rec["judge"] == pytest.approx(float((render - target).abs().mean()))
    de, std_de = colour_delta_e(render, target)
    assert (rec["colour_de"], rec["colour_std_de"]) == pytest.approx((float(de[0]), float(std_de[0])))
    assert rec["spectrum"] == pytest.approx(float(spectrum_distance(render, target)[0]))
    assert rec["ints_exact"] is None and rec["seconds"] == 1.0          # carried over from the record
    assert rec["spectrum"] != 0.5 and rec["judged_from"] == "png" and rec["judge_backbone"] == "flat"


def test_rescore_names_a_missing_render(tmp_path):
    _run_folder(tmp_path)
    (tmp_path / "photo_brick" / "ours_polish" / "judge_render.png").unlink()
    with pytest.raises(SystemExit, match="ours_polish.*judge_render.png not found"):
        photos.rescore(tmp_path, _FlatJudge())
    with pytest.raises(SystemExit, match="records.jsonl not found"):
        photos.rescore(tmp_path / "nowhere", _FlatJudge())


def test_summary_gives_structure_only_where_every_record_has_it():
    new = [_record("photo:brick", "ours", structure=0.3), _record("photo:brick", "match", structure=0.5)]
    summary = photos.summarize(new)
    assert summary["ours"]["structure"] == pytest.approx(0.3)
    assert summary["ours"]["beats_match"]["structure"] == 1.0
    old = [_record("photo:brick", "ours"), _record("photo:brick", "match", structure=0.5)]
    summary = photos.summarize(old)
    assert summary["ours"]["structure"] is None and summary["match"]["structure"] == pytest.approx(0.5)
    assert summary["ours"]["beats_match"]["structure"] is None and summary["ours"]["beats_match"]["judge"] == 0.0


def test_rescore_refuses_keep_and_targets(tmp_path, capsys):
    _run_folder(tmp_path)
    for extra in (["--keep", "ours_polish"], ["--targets", "photo:brick"]):
        assert photos.main(["--rescore", str(tmp_path), *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: --rescore") and "\n" not in err


def test_make_target_exposes_the_prior_seed_it_sampled(tmp_path):
    target = photos.make_target("photolike:wood_planks:plain", 16, tmp_path)
    assert target.prior_seed == photos.prior_seed("wood_planks")
    assert photos.make_target("photo:brick", 16, tmp_path).prior_seed is None
