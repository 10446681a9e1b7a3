"""The judge validation set's candidates (benchmarks/judge_validation.py): colour matched as claimed, pairs as stated."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import judge_validation as jv  # noqa: E402

from diffproxy.judge import colour_delta_e  # noqa: E402


def _target() -> torch.Tensor:
    g = torch.Generator().manual_seed(3)
    base = torch.tensor([0.6, 0.4, 0.3]).view(1, 3, 1, 1)
    return (base + 0.1 * torch.randn(1, 1, 32, 32, generator=g) + 0.03 * torch.randn(1, 3, 32, 32, generator=g)).clamp(0, 1)


def _rgb_moments(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    flat = x[0].flatten(1)
    return flat.mean(1), torch.cov(flat, correction=0)


def test_match_colour_gives_the_targets_rgb_mean_and_covariance():
    target = _target()
    stripes = (torch.arange(32.0) % 8 < 4).float().expand(1, 3, 32, 32) * torch.tensor([0.2, 0.5, 0.9]).view(1, 3, 1, 1)
    stripes = stripes + 0.01 * torch.randn(1, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    out = jv.match_colour(stripes, target)
    (m, c), (tm, tc) = _rgb_moments(out), _rgb_moments(target)
    assert torch.allclose(m, tm, atol=0.01) and torch.allclose(c, tc, atol=2e-3)


@pytest.mark.parametrize("blur_px", [0.0, 1.0])
def test_speckle_has_nearly_the_targets_lab_moments(blur_px):
    target = _target()
    s = jv.speckle(target, 0, blur_px)
    de, std_de = colour_delta_e(s, target)
    assert de.item() < 2.0 and std_de.item() < 2.0
    assert not torch.allclose(s, target)


def test_pairs_are_the_speckle_chains_and_p_against_every_d_and_w():
    labels = ["P", "D half size", "W paving_stones"] + [f"P+S {t} {a:g}" for t in ("white", "blurred")
                                                        for a in jv.BLENDS] + ["S white", "S blurred"]
    pairs = jv.pairs(labels)
    assert len(pairs) == 2 * 10 + 1 + 1                     # 5-long chain: 10 ordered pairs, twice
    assert ("speckle", "P+S white 0.25", "S white") in pairs and ("speckle", "P", "P+S blurred 0.75") in pairs
    assert ("scale_orientation", "P", "D half size") in pairs and ("wrong_family", "P", "W paving_stones") in pairs


@pytest.fixture(scope="module")
def brick_and_grass(tmp_path_factory):
    folder = tmp_path_factory.mktemp("photos")
    return {name: jv.candidates(name, 32, folder) for name in ("photo:brick", "photo:grass")}


def test_blends_of_pattern_and_speckle_have_the_targets_colour(brick_and_grass):
    """A blend of independent fields has less contrast than either: recoloured, as W is, it keeps the target's."""
    target, cands = brick_and_grass["photo:brick"]
    for tag in ("white", "blurred"):
        for a in jv.BLENDS:
            de, std_de = colour_delta_e(cands[f"P+S {tag} {a:g}"], target)
            assert de.item() < 1.0 and std_de.item() < 1.0


def test_speckle_differs_between_targets_whose_names_are_as_long(brick_and_grass):
    (_, a), (_, b) = brick_and_grass["photo:brick"], brick_and_grass["photo:grass"]
    corr = torch.corrcoef(torch.stack([a["S white"][0, 0].flatten(), b["S white"][0, 0].flatten()]))[0, 1]
    assert abs(corr.item()) < 0.3
