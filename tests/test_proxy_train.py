"""Proxy training: exact resume, NaN stop with the last good checkpoint kept, run-folder identity,
learning, logs and grids, the SSIM metric, held-out evaluation, proxy inversion and the commands."""

import csv
import json
import socket

import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from diffproxy import cli
from diffproxy.data import write_dataset
from diffproxy.errors import CheckpointError, DatasetError
from diffproxy.output_folder import LOCK, MANIFEST, OutputFolderError, Writer
from diffproxy.proxy import NonFiniteLossError, Trainer, inversion_benchmark
from diffproxy.proxy.batches import OnlineBatches, ShardBatches, open_batches
from diffproxy.proxy.checkpoint import list_checkpoints, load_training_checkpoint
from diffproxy.proxy.evaluate import HELD_OUT_SEED, fidelity, held_out_set
from diffproxy.proxy.inversion import integer_polish, matching_loss, starting_points
from diffproxy.proxy.ssim import ssim
from proxy_standins import STRIPES, AnalyticStripesProxy, StandInPerceptual, tiny_preset

pytestmark = pytest.mark.usefixtures("standin_generators")   # stand-ins registered per module

torch.set_num_threads(1)


def trainer(run_dir, preset=None, **kw) -> Trainer:
    preset = preset or tiny_preset()
    kw.setdefault("perceptual", StandInPerceptual())
    kw.setdefault("backbone", "standin-filters")
    return Trainer(str(run_dir), OnlineBatches(STRIPES.name, preset.network.res), preset, **kw)


def log_rows(run_dir):
    with open(run_dir / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("adversarial", [False, True])
def test_resume_reproduces_the_uninterrupted_run(tmp_path, adversarial):
    """Train 4 steps with a checkpoint at 2; resuming from it gives the same steps 3-4, bit for bit."""
    full = trainer(tmp_path / "full", adversarial=adversarial)
    full.train(4, eval_every=100, ckpt_every=2, log_every=1, progress_bar=False)

    part = trainer(tmp_path / "part", adversarial=adversarial)
    part.train(2, eval_every=100, ckpt_every=2, log_every=1, progress_bar=False)
    resumed = trainer(tmp_path / "part", adversarial=adversarial, resume=True)
    assert resumed.progress.step == 2
    resumed.train(4, eval_every=100, ckpt_every=2, log_every=1, progress_bar=False)

    for a, b in zip(full.network.state_dict().values(), resumed.network.state_dict().values()):
        assert torch.equal(a, b)
    if adversarial:
        for a, b in zip(full.adv.critic.state_dict().values(), resumed.adv.critic.state_dict().values()):
            assert torch.equal(a, b)
    def losses(d):
        return [(r["step"], r["loss"]) for r in log_rows(d) if r["loss"]]

    assert losses(tmp_path / "full") == losses(tmp_path / "part")
    assert [r["step"] for r in log_rows(tmp_path / "part") if r["loss"]] == ["1", "2", "3", "4"]


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path):
    class PoisonedAfter(StandInPerceptual):
        calls = 0

        def forward(self, x, target, reduction="mean"):
            out = super().forward(x, target, reduction)
            PoisonedAfter.calls += 1
            return {k: v * float("nan") for k, v in out.items()} if PoisonedAfter.calls > 3 else out

    t = trainer(tmp_path / "run", perceptual=PoisonedAfter())
    with pytest.raises(NonFiniteLossError, match="step 3.*last good checkpoint"):
        t.train(10, eval_every=100, ckpt_every=2, log_every=1, progress_bar=False)
    ckpts = list_checkpoints(tmp_path / "run" / "checkpoints")
    assert [c.name for c in ckpts] == ["step_000000002"]
    tensors, card, _ = load_training_checkpoint(ckpts[0])
    assert all(torch.isfinite(v).all() for v in tensors.values())
    assert card["steps"] == 2
    assert all(torch.isfinite(p).all() for p in t.network.parameters()), "the bad update was not applied"


def test_run_folder_of_another_run_is_refused_and_nothing_is_overwritten(tmp_path):
    t = trainer(tmp_path / "run")
    t.train(2, eval_every=1, ckpt_every=2, progress_bar=False)
    before = (tmp_path / "run" / "run.json").read_text()
    with pytest.raises(CheckpointError, match="different run.*preset"):
        trainer(tmp_path / "run", preset=tiny_preset("fourier"), resume=True)
    with pytest.raises(CheckpointError, match="already holds this run.*--resume"):
        trainer(tmp_path / "run")
    with pytest.raises(CheckpointError, match="different run.*backbone"):
        trainer(tmp_path / "run", perceptual=None, resume=True)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(CheckpointError, match="not empty"):
        trainer(tmp_path / "other")
    assert (tmp_path / "run" / "run.json").read_text() == before
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


def _recorded(run_dir):
    return set(json.loads((run_dir / MANIFEST).read_text())["files"])


def _on_disk(run_dir):
    return {p.relative_to(run_dir).as_posix() for p in run_dir.rglob("*") if p.is_file() and p.name not in (MANIFEST, LOCK)}


def test_every_file_of_a_run_is_recorded_and_a_foreign_one_refuses_resume(tmp_path):
    run = tmp_path / "run"
    with trainer(run, keep_checkpoints=1) as t:
        t.train(4, eval_every=2, ckpt_every=2, log_every=1, progress_bar=False)
    assert not (run / LOCK).exists()
    assert json.loads((run / MANIFEST).read_text())["owner"] == "train"
    assert _recorded(run) == _on_disk(run)          # the rotated-out checkpoint's record went with it
    assert {"run.json", "log.csv", "best.safetensors", "best.json"} <= _recorded(run)
    (run / "notes.txt").write_text("mine")
    with pytest.raises(CheckpointError, match=r"holds files diffproxy did not write \(notes.txt\)"):
        trainer(run, resume=True)
    assert (run / "notes.txt").read_text() == "mine" and not (run / LOCK).exists()
    (run / "notes.txt").unlink()
    with trainer(run, keep_checkpoints=1, resume=True) as t:
        assert t.progress.step == 4 and t.train(6, eval_every=2, ckpt_every=2, progress_bar=False).step == 6
    assert _recorded(run) == _on_disk(run)


def test_a_second_writer_is_refused_and_a_dead_writers_lock_is_taken_over(tmp_path):
    import subprocess
    import sys

    run = tmp_path / "run"
    with trainer(run) as t:
        t.train(2, eval_every=2, ckpt_every=2, progress_bar=False)
    before = (run / "log.csv").read_text()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (run / LOCK).write_text(Writer(sleeper.pid, socket.gethostname()).line())
        with pytest.raises(OutputFolderError, match=f"in use by another diffproxy process \\(pid {sleeper.pid}\\)"):
            trainer(run, resume=True)
        with pytest.raises(OutputFolderError, match="in use"):
            trainer(tmp_path / "run", resume=True)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert (run / "log.csv").read_text() == before
    with trainer(run, resume=True) as t:             # the lock's process is dead: taken over
        assert t.progress.step == 2 and t.train(3, eval_every=3, ckpt_every=3, progress_bar=False).step == 3


def test_a_run_written_before_manifests_resumes_and_its_files_are_recorded(tmp_path):
    run = tmp_path / "run"
    with trainer(run) as t:
        t.train(2, eval_every=2, ckpt_every=2, progress_bar=False)
    (run / MANIFEST).unlink()
    with trainer(run, resume=True) as t:
        assert t.progress.step == 2
        t.train(3, eval_every=3, ckpt_every=3, progress_bar=False)
    assert _recorded(run) == _on_disk(run)


def test_training_learns_and_writes_log_grid_and_best_weights(tmp_path):
    t = trainer(tmp_path / "run", perceptual=None, backbone=None, preset=tiny_preset(perceptual_every=0, batch=8))
    first = t.evaluate()[0]["l1"]
    t.train(60, eval_every=30, ckpt_every=30, log_every=10, progress_bar=False)
    rows = log_rows(tmp_path / "run")
    evals = [float(r["eval_l1"]) for r in rows if r["eval_l1"]]
    assert evals[-1] < 0.8 * first, (first, evals)
    assert [r["step"] for r in rows] == ["10", "20", "30", "40", "50", "60"]
    assert sorted(p.name for p in (tmp_path / "run" / "grids").iterdir()) == ["step_000000030.png",
                                                                              "step_000000060.png"]
    card = json.loads((tmp_path / "run" / "best.json").read_text())
    assert card["generator"] == STRIPES.name and card["fidelity"]["l1"] == pytest.approx(min(evals), rel=1e-4)
    assert card["samples_seen"] in (240, 480) and card["backbone"] is None


def test_dataset_batches_cover_each_epoch_once_and_train_at_the_network_resolution(tmp_path):
    write_dataset(tmp_path / "data", STRIPES.name, 12, res=32, shard_size=5, progress=False)
    batches = open_batches(str(tmp_path / "data"), STRIPES.name, res=16)
    assert isinstance(batches, ShardBatches) and batches.res == 32
    epoch = torch.cat([batches.batch(step, 4)[0] for step in range(3)])
    items = torch.stack([batches.dataset[i][0] for i in range(12)])
    assert sorted(map(tuple, epoch.tolist())) == sorted(map(tuple, items.tolist()))
    assert torch.equal(batches.batch(1, 4, rank=1, world=2)[0], batches.batch(3, 4)[0])  # rank r of step s
    t = Trainer(str(tmp_path / "run"), batches, tiny_preset(perceptual_every=0))
    t.train(2, eval_every=2, ckpt_every=2, progress_bar=False)
    assert t.progress.images_seen == 8 and json.loads((tmp_path / "run" / "run.json").read_text())["data"]["kind"] == "shards"
    with pytest.raises(DatasetError, match="holds generator '_proxytest_stripes', not 'brick'"):
        open_batches(str(tmp_path / "data"), "brick", res=16)


def test_held_out_set_is_disjoint_from_training_and_rendered_with_the_generator_seed():
    held = held_out_set(STRIPES.name, 6, 16, seed=0)
    assert held.sample_seed == HELD_OUT_SEED
    np.testing.assert_allclose(held.images[0, 0].numpy(), STRIPES.render(held.params[0], 16, seed=0))
    train_theta, _ = OnlineBatches(STRIPES.name, 16).batch(0, 6)
    assert not torch.equal(train_theta, held.theta)


def test_ssim_matches_scikit_image_and_fidelity_of_a_perfect_copy():
    g = torch.Generator().manual_seed(0)
    a = torch.rand(2, 1, 40, 40, generator=g, dtype=torch.float64)
    b = (a + 0.2 * torch.randn(a.shape, generator=g, dtype=torch.float64)).clamp(0, 1)
    ref = [structural_similarity(a[i, 0].numpy(), b[i, 0].numpy(), gaussian_weights=True, sigma=1.5,
                                 use_sample_covariance=False, data_range=1.0) for i in range(2)]
    np.testing.assert_allclose(ssim(a, b).numpy(), ref, atol=1e-6)
    perfect = fidelity(a.float(), a.float())
    assert perfect["l1"] == 0 and perfect["ssim"] == pytest.approx(1.0, abs=1e-5)


def test_inversion_through_an_exact_proxy_recovers_the_parameters():
    result = inversion_benchmark(AnalyticStripesProxy(16), StandInPerceptual(), n=4, restarts=4, steps=80, lr=0.05)
    assert result["discrete_exact_share"] == 1.0
    assert set(result["discrete_exact_by_param"]) == {"count", "horizontal"}  # the fixed parameter is not scored
    assert result["continuous_mean_abs_error"] < 0.05
    assert set(result["continuous_error_by_param"]) == {"contrast"}


def test_inversion_init_search_and_the_real_generator_oracle():
    proxy = AnalyticStripesProxy(16)
    result = inversion_benchmark(proxy, StandInPerceptual(), n=3, restarts=2, steps=40, lr=0.05, search=64,
                                 oracle=True, polish=True)
    assert result["search"] == 64
    assert result["polished_discrete_exact_share"] == result["polished_all_discrete_exact_share"] == 1.0
    assert result["oracle_discrete_exact_share"] == 1.0 and result["oracle_identifiable_targets"] == 3
    assert result["discrete_exact_share_on_identifiable"] == result["discrete_exact_share"] == 1.0


def test_integer_polish_moves_wrong_counts_to_the_real_optimum():
    proxy, perceptual = AnalyticStripesProxy(16), StandInPerceptual()
    held = held_out_set(STRIPES.name, 2, 16, seed=0)
    for i in range(2):
        wrong = held.theta[i].clone()
        wrong[0] = (wrong[0] + 0.3) % 1.0                       # another count, same continuous values
        assert STRIPES.space.denormalize(wrong.double().numpy())["count"] != held.params[i]["count"]
        polished = STRIPES.space.denormalize(integer_polish(proxy, wrong, held.images[i:i + 1],
                                                            perceptual).double().numpy())
        discrete = [s.name for s in STRIPES.space if s.kind != "float" and not s.is_fixed]
        assert discrete and all(polished[k] == held.params[i][k] for k in discrete)
        assert polished["contrast"] == pytest.approx(held.params[i]["contrast"], abs=1e-6)  # left alone


def test_init_search_starts_where_the_proxy_loss_is_lowest():
    proxy, perceptual = AnalyticStripesProxy(16), StandInPerceptual()
    held = held_out_set(STRIPES.name, 1, 16, seed=0)
    random = starting_points(proxy, held.images, perceptual, restarts=3, search=0, seed=5)
    searched = starting_points(proxy, held.images, perceptual, restarts=3, search=200, seed=5)
    assert random.shape == searched.shape == (3, len(proxy.space))
    with torch.no_grad():
        lr, ls = (matching_loss(proxy(t), held.images, perceptual) for t in (random, searched))
    assert torch.all(ls[:-1] <= ls[1:])                                # best first
    assert torch.all(ls <= lr.sort().values + 1e-6)                     # each rank no worse than chance


def test_train_and_proxy_eval_commands(tmp_path, capsys, monkeypatch):
    missing = tuple(c for c in ("train", "proxy_eval") if c not in cli.COMMANDS)
    monkeypatch.setattr(cli, "COMMANDS", cli.COMMANDS + missing)
    run = tmp_path / "run"
    args = ["train", STRIPES.name, "-o", str(run), "--preset", "cpu", "--steps", "2", "--batch", "2",
            "--perceptual-every", "0", "--eval-n", "4", "--eval-every", "2", "--ckpt-every", "2", "--quiet", "--threads", "1"]
    assert cli.main(args) == 0
    assert json.loads(capsys.readouterr().out)["step"] == 2
    assert cli.main(args) == 2  # the folder now holds this run: refused without --resume
    assert "--resume" in capsys.readouterr().err
    (run / "notes.txt").write_text("mine")         # a file diffproxy did not write: refused, kept
    assert cli.main(args + ["--resume"]) == 2
    err = capsys.readouterr().err
    assert "did not write (notes.txt)" in err and err.strip().count("\n") == 0
    assert (run / "notes.txt").read_text() == "mine"
    (run / "notes.txt").unlink()
    assert cli.main(args[:7] + ["3"] + args[8:] + ["--resume"]) == 0
    assert json.loads(capsys.readouterr().out)["step"] == 3
    assert not (run / LOCK).exists()                # released when the command ends
    out = tmp_path / "eval"
    assert cli.main(["proxy-eval", str(run), "--n", "4", "--inversion", "1", "--restarts", "1",
                     "--inversion-steps", "2", "--l1-only", "--json", "-o", str(out), "--threads", "1"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["fidelity"]["n"] == 4 and 0 <= report["fidelity"]["l1"] <= 1
    assert report["inversion"]["n"] == 1
    assert (out / "grid.png").is_file() and json.loads((out / "eval.json").read_text()) == report
    assert cli.main(["train", "no_such_generator", "-o", str(tmp_path / "x")]) == 2
    assert "unknown generator 'no_such_generator'" in capsys.readouterr().err


def test_a_run_written_with_the_old_bool_count_pairs_resumes(tmp_path):
    import dataclasses

    preset = tiny_preset("fourier")
    preset = dataclasses.replace(preset, network=dataclasses.replace(preset.network, count_harmonics=1,
                                                                      count_pairs="equal"))
    trainer(tmp_path / "run", preset=preset).train(2, eval_every=2, ckpt_every=2, progress_bar=False)
    identity = json.loads((tmp_path / "run" / "run.json").read_text())
    identity["network"]["count_pairs"] = True  # how runs started before the field became a string say it
    (tmp_path / "run" / "run.json").write_text(json.dumps(identity))
    t = trainer(tmp_path / "run", preset=preset, resume=True)
    assert t.train(3, eval_every=3, ckpt_every=3, progress_bar=False).step == 3
