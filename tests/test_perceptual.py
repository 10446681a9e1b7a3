"""Perceptual module: weight loading and its errors, the offline fallbacks, Gram, and the losses."""

import argparse
import warnings

import pytest
import torch
from safetensors.torch import save_file

from diffproxy import perceptual
from diffproxy.errors import CheckpointError, ImageError, ParamError
from diffproxy.perceptual import (FALLBACK, REQUIRED_LAYERS, PerceptualLoss, build_fallback, gram, is_fallback, load_backbone,
                                  vgg19_features)
from diffproxy.perceptual import weights as weights_module


@pytest.fixture(scope="module")
def torchvision_state() -> dict:
    """A random VGG19 state dict in torchvision's full layout (trunk plus a classifier entry)."""
    torch.manual_seed(0)
    state = {f"features.{k}": v.clone() for k, v in vgg19_features().state_dict().items()}
    state["classifier.0.weight"] = torch.zeros(4, 4)  # ignored, as torchvision's classifier is
    return state


@pytest.fixture(scope="module")
def random_vgg():
    return build_fallback("vgg19-random-avgpool-seed0")


@pytest.fixture(scope="module")
def gabor():
    return build_fallback("gabor-pyramid")


@pytest.fixture
def no_weights_anywhere(monkeypatch, tmp_path):
    """An empty hub cache, no environment variable, no network."""
    monkeypatch.delenv(weights_module.ENV_VAR, raising=False)
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    monkeypatch.setattr(weights_module, "_reachable", lambda url, timeout=0: False)
    monkeypatch.setattr(weights_module, "_unreachable", False)


def _assert_holds(backbone, state):
    for key, value in backbone.state_dict().items():
        assert torch.equal(value, state[key]), key


# ---- weight resolution and loading ----

def test_explicit_pth_path_loads_a_torchvision_state_dict(tmp_path, torchvision_state, no_weights_anywhere):
    path = tmp_path / "vgg19.pth"
    torch.save(torchvision_state, path)
    backbone = load_backbone("auto", weights=path)
    assert backbone.name == "vgg19-imagenet" and backbone.source == str(path)
    assert set(backbone.state_dict()) == {k for k in torchvision_state if k.startswith("features.")}
    _assert_holds(backbone, torchvision_state)


def test_env_var_safetensors_loads_and_avgpool_variant(tmp_path, monkeypatch, torchvision_state, no_weights_anywhere):
    path = tmp_path / "vgg19.safetensors"
    save_file(torchvision_state, str(path))
    monkeypatch.setenv(weights_module.ENV_VAR, str(path))
    backbone = load_backbone("vgg19-imagenet-avgpool")
    assert backbone.name == "vgg19-imagenet-avgpool"
    assert isinstance(backbone.features[4], torch.nn.AvgPool2d)
    _assert_holds(backbone, torchvision_state)


def test_hub_cache_is_found(tmp_path, monkeypatch, torchvision_state, no_weights_anywhere):
    cached = weights_module.hub_cache_path()
    cached.parent.mkdir(parents=True)
    torch.save(torchvision_state, cached)
    backbone = load_backbone("auto")
    assert backbone.name == "vgg19-imagenet" and backbone.source == str(cached)
    assert isinstance(backbone.features[4], torch.nn.MaxPool2d)


def test_explicit_path_wins_over_env_var(tmp_path, monkeypatch, torchvision_state, no_weights_anywhere):
    monkeypatch.setenv(weights_module.ENV_VAR, str(tmp_path / "absent.pth"))
    path = tmp_path / "given.pth"
    torch.save(torchvision_state, path)
    assert load_backbone("auto", weights=path).source == str(path)


def test_wrong_shapes_and_keys_are_clear_checkpoint_errors(tmp_path, torchvision_state, no_weights_anywhere):
    bad_shape = dict(torchvision_state, **{"features.2.weight": torch.zeros(64, 32, 3, 3)})
    torch.save(bad_shape, tmp_path / "shape.pth")
    with pytest.raises(CheckpointError, match=r"features\.2\.weight.*\(64, 32, 3, 3\)"):
        load_backbone("auto", weights=tmp_path / "shape.pth")
    missing = {k: v for k, v in torchvision_state.items() if k != "features.34.bias"}
    save_file(missing, str(tmp_path / "missing.safetensors"))
    with pytest.raises(CheckpointError, match=r"missing\.safetensors.*missing features\.34\.bias"):
        load_backbone("auto", weights=tmp_path / "missing.safetensors")


def test_unreadable_foreign_or_absent_files_are_checkpoint_errors(tmp_path, monkeypatch, no_weights_anywhere):
    garbage = tmp_path / "garbage.pth"
    garbage.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="garbage.pth"):
        load_backbone("auto", weights=garbage)
    pickled = tmp_path / "code.pth"   # arbitrary objects are refused: weights_only loading
    torch.save({"features.0.weight": argparse.Namespace(payload=1)}, pickled)
    with pytest.raises(CheckpointError, match="code.pth"):
        load_backbone("auto", weights=pickled)
    with pytest.raises(CheckpointError, match="absent.pth.*weights argument"):
        load_backbone("auto", weights=tmp_path / "absent.pth")
    monkeypatch.setenv(weights_module.ENV_VAR, str(tmp_path / "typo.pth"))
    with pytest.raises(CheckpointError, match=r"typo\.pth.*DIFFPROXY_VGG19_WEIGHTS"):
        load_backbone("auto")


def test_offline_auto_falls_back_with_one_stderr_line_and_imagenet_by_name_fails(no_weights_anywhere, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error")                     # a note on stderr, not a Python warning
        backbone = load_backbone("auto")
    assert backbone.name == FALLBACK and is_fallback(FALLBACK) and not is_fallback("vgg19-imagenet")
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("diffproxy: note: ") and f"'{FALLBACK}'" in err
    with pytest.raises(CheckpointError, match="DIFFPROXY_VGG19_WEIGHTS"):
        load_backbone("vgg19-imagenet")


def test_unknown_names_and_misplaced_weights_are_param_errors(tmp_path):
    with pytest.raises(ParamError, match="unknown backbone 'vgg16'.*gabor-pyramid"):
        load_backbone("vgg16")
    with pytest.raises(ParamError, match="weights file"):
        load_backbone("gabor-pyramid", weights=tmp_path / "x.pth")
    assert load_backbone("fallback").name == FALLBACK


# ---- backbones ----

def test_fallbacks_are_deterministic_frozen_and_seeded(random_vgg, gabor):
    x = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    again = build_fallback("vgg19-random-avgpool-seed0")
    other = build_fallback("vgg19-random-avgpool-seed1")
    a, b, c = (m(x, ["relu3_1"])["relu3_1"] for m in (random_vgg, again, other))
    assert torch.equal(a, b) and not torch.allclose(a, c)
    assert torch.equal(gabor(x)["relu2_1"], build_fallback("gabor-pyramid")(x)["relu2_1"])
    for backbone in (random_vgg, gabor):
        assert not any(p.requires_grad for p in backbone.parameters())


def test_backbones_return_the_required_layers_for_gray_and_rgb(random_vgg, gabor):
    gray = torch.rand(2, 1, 32, 32)
    for backbone in (random_vgg, gabor):
        out = backbone(gray)
        assert set(REQUIRED_LAYERS) <= set(out)
        rgb = backbone(gray.expand(-1, 3, -1, -1))
        assert all(torch.equal(out[k], rgb[k]) for k in REQUIRED_LAYERS)  # gray is replicated
        assert backbone(gray.double(), ["relu2_1"])["relu2_1"].dtype == torch.float32
    assert random_vgg(gray)["relu5_1"].shape == (2, 512, 2, 2)


def test_random_vgg_activations_have_unit_rms_on_calibration(random_vgg):
    out = random_vgg(perceptual.calibration_images(), ["relu1_1", "relu3_2", "relu5_4"])
    for layer, f in out.items():
        assert f.square().mean().sqrt().item() == pytest.approx(1.0, rel=1e-3), layer


def test_bad_inputs_name_the_problem(random_vgg):
    with pytest.raises(ImageError, match=r"\[B, 1 or 3, H, W\]"):
        random_vgg(torch.rand(1, 2, 32, 32))
    with pytest.raises(ImageError, match="too small for layer 'relu5_1'"):
        random_vgg(torch.rand(1, 3, 8, 8), ["relu5_1"])
    with pytest.raises(ParamError, match="no layer 'relu9_9'"):
        PerceptualLoss(random_vgg, feature_layers=("relu9_9",))
    with pytest.raises(ParamError, match="at least one"):
        PerceptualLoss(random_vgg, feature_layers=(), style_layers=())


# ---- Gram and losses ----

def test_gram_matches_a_hand_computation():
    f = torch.arange(2 * 3 * 2 * 2, dtype=torch.float64).reshape(2, 3, 2, 2)
    expected = torch.empty(2, 3, 3, dtype=torch.float64)
    for b in range(2):
        for i in range(3):
            for j in range(3):
                expected[b, i, j] = sum(f[b, i].flatten()[k] * f[b, j].flatten()[k] for k in range(4)) / 4
    assert torch.allclose(gram(f), expected)
    assert gram(f)[0, 0, 0].item() == pytest.approx((0 + 1 + 4 + 9) / 4)


@pytest.mark.parametrize("which", ["random_vgg", "gabor"])
def test_losses_are_zero_for_identical_positive_otherwise_with_useful_gradients(which, request):
    loss = PerceptualLoss(request.getfixturevalue(which), scales=(1.0, 0.5))
    target = torch.rand(1, 1, 48, 48, generator=torch.Generator().manual_seed(2))
    same = loss(target.expand(3, -1, -1, -1), target, reduction="none")
    assert all(v.shape == (3,) and torch.all(v.abs() < 1e-6) for v in same.values())
    x = torch.rand(3, 3, 48, 48, generator=torch.Generator().manual_seed(3)).requires_grad_(True)
    out = loss(x, target, reduction="none")
    assert all(v.shape == (3,) and torch.all(v > 0) for v in out.values())
    mean = loss(x, target)
    assert all(mean[k].dim() == 0 and torch.isclose(mean[k], out[k].mean()) for k in out)
    for term in ("feature", "style"):
        (grad,) = torch.autograd.grad(mean[term], x, retain_graph=True)
        assert torch.isfinite(grad).all() and grad.abs().sum() > 0, term


def test_precomputed_target_features_equal_the_image_target(random_vgg):
    loss = PerceptualLoss(random_vgg)
    x, target = torch.rand(2, 1, 32, 32), torch.rand(1, 1, 32, 32)
    direct = loss(x, target, reduction="none")
    pre = loss(x, loss.features(target), reduction="none")
    assert all(torch.equal(direct[k], pre[k]) for k in direct)
    assert loss.backbone_name == "vgg19-random-avgpool-seed0"


def test_default_weights_make_unrelated_textures_score_about_one(gabor):
    images = perceptual.calibration_images()
    out = PerceptualLoss(gabor)(images, images.roll(1, dims=0))
    assert out["feature"].item() == pytest.approx(1.0, rel=1e-3)
    assert out["style"].item() == pytest.approx(1.0, rel=1e-3)


def test_explicit_weights_sizes_and_batches_are_checked(gabor):
    loss = PerceptualLoss(gabor, feature_layers=("relu2_2",), style_layers=("relu1_1",),
                          feature_weights={"relu2_2": 2.0}, style_weights=[0.0])
    x, t = torch.rand(2, 1, 32, 32), torch.rand(1, 1, 32, 32)
    assert loss(x, t)["style"].item() == 0.0
    scaled = PerceptualLoss(gabor, feature_layers=("relu2_2",), style_layers=(), feature_weights=[4.0])
    assert torch.isclose(scaled(x, t)["feature"], 2 * loss(x, t)["feature"])
    with pytest.raises(ParamError, match="feature_weights"):
        PerceptualLoss(gabor, feature_weights=[1.0])
    with pytest.raises(ParamError, match="reduction"):
        loss(x, t, reduction="sum")
    with pytest.raises(ImageError, match="target batch 3"):
        loss(x, torch.rand(3, 1, 32, 32))
    with pytest.raises(ImageError, match="aligned"):
        loss(x, torch.rand(1, 1, 64, 64))
    style_only = PerceptualLoss(gabor, feature_layers=())
    assert style_only(x, torch.rand(1, 1, 64, 64))["style"].item() > 0  # Grams need no alignment
