"""Checkpoints and loading: safetensors + model card, the frozen proxy, export, and clear errors for
truncated, foreign, mismatched or unsafe files."""

import json
import os
import pickle

import pytest
import torch
from safetensors.torch import save_file

from diffproxy.checksum import sha256_file
from diffproxy.errors import CheckpointError, ParamError
from diffproxy.proxy import FrozenProxy, Trainer, export, load
from diffproxy.proxy import loading
from diffproxy.proxy.batches import OnlineBatches
from diffproxy.proxy.checkpoint import (STATE_FILE, list_checkpoints, load_training_checkpoint, read_card,
                                        read_weights, save_training_checkpoint, write_weights)
from proxy_standins import STRIPES, tiny_preset

pytestmark = pytest.mark.usefixtures("standin_generators")   # stand-ins registered per module

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("proxy") / "run"
    t = Trainer(str(root), OnlineBatches(STRIPES.name, 16), tiny_preset(perceptual_every=0), init_seed=3)
    t.train(2, eval_every=2, ckpt_every=2, progress_bar=False)
    return root


def test_loaded_proxy_is_frozen_deterministic_and_described(run_dir):
    proxy = load(run_dir)
    assert isinstance(proxy, FrozenProxy)
    assert proxy.generator == STRIPES.name and proxy.seed == 0 and proxy.res == 16
    assert proxy.space.fingerprint() == STRIPES.space.fingerprint()
    assert proxy.card["fingerprint"] == STRIPES.space.fingerprint() and proxy.card["steps"] == 2
    assert proxy.card["network"]["arch"] == "stylegan2" and proxy.card["fidelity"]["n"] == 8
    assert not proxy.training and not any(p.requires_grad for p in proxy.parameters())
    proxy.train()
    assert not proxy.training
    theta = torch.rand(3, len(STRIPES.space), requires_grad=True)
    out = proxy(theta)
    assert out.shape == (3, 1, 16, 16) and out.min() >= 0 and out.max() <= 1
    assert torch.equal(out, proxy(theta))
    out.mean().backward()
    assert torch.isfinite(theta.grad).all() and theta.grad.abs().sum() > 0
    with pytest.raises(ParamError, match=r"expects θ of shape \[B, 4\] \(count, contrast, fixed, horizontal\)"):
        proxy(torch.rand(3, 2))


def test_checkpoint_folder_and_weights_file_load_the_same_weights(run_dir):
    ckpt = list_checkpoints(run_dir / "checkpoints")[-1]
    a, b = load(ckpt), load(ckpt / "weights.safetensors")
    theta = torch.rand(2, len(STRIPES.space))
    assert torch.equal(a(theta), b(theta))
    assert load(run_dir)(theta).shape == a(theta).shape


def test_weights_file_carries_its_card_and_never_pickles(tmp_path):
    card = {"format": "diffproxy-proxy/1", "generator": "x"}
    path = write_weights(tmp_path / "w.safetensors", {"net.a": torch.arange(4.0)}, card)
    tensors, read = read_weights(path)
    assert read == card == read_card(path)
    assert torch.equal(tensors["net.a"], torch.arange(4.0))
    assert b"\x80\x04" not in path.read_bytes()[:8]  # not a pickle stream


def test_truncated_foreign_and_missing_files_are_clear_errors(run_dir, tmp_path):
    data = (run_dir / "best.safetensors").read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cut.safetensors.*truncated or corrupt"):
        load(tmp_path / "cut.safetensors")
    save_file({"w": torch.zeros(2)}, str(tmp_path / "foreign.safetensors"))
    with pytest.raises(CheckpointError, match="not a diffproxy proxy"):
        load(tmp_path / "foreign.safetensors")
    (tmp_path / "noise.bin").write_bytes(os.urandom(64))
    with pytest.raises(CheckpointError, match="noise.bin"):
        load(tmp_path / "noise.bin")
    with pytest.raises(CheckpointError, match="no proxy 'no_such_model'.*shipped"):
        load("no_such_model")
    with pytest.raises(CheckpointError, match="holds no best.safetensors"):
        load(tmp_path)


def _rewrite_card(src, dst, **changes):
    tensors, card = read_weights(src)
    return write_weights(dst, tensors, {**card, **changes})


def test_fingerprint_mismatch_with_the_registered_generator_is_refused(run_dir, tmp_path):
    bad = _rewrite_card(run_dir / "best.safetensors", tmp_path / "fp.safetensors", fingerprint="0123456789abcdef")
    with pytest.raises(CheckpointError, match="parameter space 0123456789abcdef.*retrain"):
        load(bad)


def test_unregistered_generator_falls_back_to_the_space_in_the_card(run_dir, tmp_path):
    ok = _rewrite_card(run_dir / "best.safetensors", tmp_path / "elsewhere.safetensors", generator="_not_registered")
    assert load(ok).space.fingerprint() == STRIPES.space.fingerprint()
    tensors, card = read_weights(ok)
    card["space"][1]["artist_high"] = 0.95  # the stored space no longer matches its fingerprint
    write_weights(tmp_path / "tampered.safetensors", tensors, card)
    with pytest.raises(CheckpointError, match="does not match its fingerprint"):
        load(tmp_path / "tampered.safetensors")


def test_wrong_architecture_or_shapes_are_refused(run_dir, tmp_path):
    tensors, card = read_weights(run_dir / "best.safetensors")
    wider = {**card, "network": {**card["network"], "cmax": 32}}
    write_weights(tmp_path / "arch.safetensors", tensors, wider)
    with pytest.raises(CheckpointError, match="arch.safetensors.*do not fit"):
        load(tmp_path / "arch.safetensors")
    write_weights(tmp_path / "cfg.safetensors", tensors, {**card, "network": {**card["network"], "arch": "vit"}})
    with pytest.raises(CheckpointError, match="network config is unusable"):
        load(tmp_path / "cfg.safetensors")


def test_export_ships_weights_and_card_loadable_by_name(run_dir, tmp_path, monkeypatch):
    out = export(run_dir, tmp_path, card_updates={"evaluation": {"l1": 0.5}})
    assert out == tmp_path / f"{STRIPES.name}.safetensors"
    card = json.loads(out.with_suffix(".json").read_text())
    assert card.pop("weights_sha256") == sha256_file(out)
    assert card == read_card(out) and card["evaluation"] == {"l1": 0.5}
    monkeypatch.setattr(loading, "MODELS_DIR", tmp_path)
    by_name = load(STRIPES.name)
    theta = torch.rand(2, len(STRIPES.space))
    assert torch.equal(by_name(theta), load(run_dir)(theta))


def test_a_weight_file_with_flipped_bytes_is_refused(run_dir, tmp_path):
    out = export(run_dir, tmp_path)
    data = bytearray(out.read_bytes())
    data[-7] ^= 0xFF                               # inside the last tensor: it still parses
    out.write_bytes(bytes(data))
    read_weights(out)
    with pytest.raises(CheckpointError, match="is corrupt: its SHA-256 differs"):
        load(out)


@pytest.mark.parametrize("name", sorted(p.stem for p in loading.MODELS_DIR.glob("*.json")))
def test_every_shipped_card_holds_the_checksum_of_its_weights(name):
    card = json.loads((loading.MODELS_DIR / f"{name}.json").read_text())
    assert card["weights_sha256"] == sha256_file(loading.MODELS_DIR / f"{name}.safetensors")


def test_training_state_is_read_with_weights_only(run_dir, tmp_path):
    ckpt = list_checkpoints(run_dir / "checkpoints")[-1]
    tensors, card, state = load_training_checkpoint(ckpt)
    assert state["progress"]["step"] == 2 and "optimizer" in state and "rng" in state

    class Exploit:
        def __reduce__(self):
            return (os.system, ("echo pwned > " + str(tmp_path / "pwned"),))

    evil = save_training_checkpoint(tmp_path / "ckpts", 5, tensors, card, {"x": 1})
    (evil / STATE_FILE).write_bytes(pickle.dumps({"x": Exploit()}, protocol=2))
    with pytest.raises(CheckpointError, match="cannot be read safely"):
        load_training_checkpoint(evil)
    assert not (tmp_path / "pwned").exists()


def test_checkpoints_are_atomic_and_pruned(run_dir, tmp_path):
    tensors, card = read_weights(run_dir / "best.safetensors")
    root = tmp_path / "ckpts"
    (root / ".tmp-step_000000009-1").mkdir(parents=True)  # a crash mid-write leaves only this
    for step in (1, 2, 3, 4):
        save_training_checkpoint(root, step, tensors, card, {"step": step}, keep=2)
    assert [p.name for p in list_checkpoints(root)] == ["step_000000003", "step_000000004"]
    save_training_checkpoint(root, 4, tensors, card, {"step": 40}, keep=2)  # same step again: replaced
    assert load_training_checkpoint(root / "step_000000004")[2] == {"step": 40}


def test_init_from_starts_a_new_run_from_another_proxys_weights(run_dir, tmp_path):
    t = Trainer(str(tmp_path / "next"), OnlineBatches(STRIPES.name, 16), tiny_preset(perceptual_every=0),
                init_from=str(run_dir), init_seed=99)
    theta = torch.rand(2, len(STRIPES.space))
    with torch.no_grad():
        assert torch.equal(t.network(theta), load(run_dir)(theta))
    assert json.loads((tmp_path / "next" / "run.json").read_text())["init_from"] == str(run_dir)
    with pytest.raises(CheckpointError, match="do not fit"):
        Trainer(str(tmp_path / "other"), OnlineBatches(STRIPES.name, 16), tiny_preset("fourier", perceptual_every=0),
                init_from=str(run_dir))
    assert not (tmp_path / "other").exists()
