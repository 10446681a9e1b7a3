"""Training a proxy: the loop, held-out evaluation, checkpoints, exact resume and the loss log.

One `Trainer` owns a run folder (`RunDirectory`). Each step draws batch `step` from a stateless
source, so resuming from a checkpoint (weights, Adam state, critic, step, RNG states) reproduces
the uninterrupted run. A non-finite loss stops the run before the bad update is applied, keeping
the last good checkpoint. Under torchrun every rank trains on its own batches through
DistributedDataParallel and rank 0 alone writes files, holding the run folder's lock from the
Trainer's creation to `close()` (`RunDirectory`, `output_folder`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from tqdm import tqdm

from .. import generators, output_folder
from ..errors import CheckpointError, DiffproxyError
from ..images import atomic_write_bytes, ensure_writable_dir, save_png
from . import distributed
from .batches import TrainingBatches
from .card import card_space, make_card
from .checkpoint import (capture_rng, list_checkpoints, load_training_checkpoint, prefixed, read_weights,
                         restore_rng, save_training_checkpoint, unprefixed, write_weights)
from .config import TrainConfig
from .critic import AdversarialTerm
from .evaluate import comparison_grid, fidelity, held_out_set, predict
from .loading import BEST_FILE, NET_PREFIX, load_network_state, resolve
from .loss import ReconstructionLoss
from .network import ProxyNetwork
from .presets import Preset
from .run_dir import RunDirectory

CRITIC_PREFIX = "critic"


class NonFiniteLossError(DiffproxyError):
    """The training loss became NaN or Inf; the run stopped and its last good checkpoint is kept."""


@dataclass
class Progress:
    step: int = 0
    images_seen: int = 0
    wall_s: float = 0.0
    best_l1: float = math.inf
    last_eval: dict[str, float] | None = None


class Trainer:
    """Trains `preset`'s network on `batches` inside `run_dir`.

    `perceptual` is a `diffproxy.perceptual.PerceptualLoss`-like module (None: L1 only) and
    `backbone` its name, recorded in the run's identity and model cards. `adversarial` defaults to
    the generator's `stochastic` flag. `init_from` starts a new run from another proxy's weights.
    """

    def __init__(self, run_dir: str, batches: TrainingBatches, preset: Preset, *, train: TrainConfig | None = None,
                 perceptual: nn.Module | None = None, backbone: str | None = None, device: str = "cpu",
                 adversarial: bool | None = None, resume: bool = False, init_from: str | None = None,
                 init_seed: int = 0, keep_checkpoints: int = 3) -> None:
        self.ctx, self.device = distributed.setup(device)
        self.batches, self.preset = batches, preset
        self.cfg = train or preset.train
        self.generator = generators.get(batches.generator)
        self.space = self.generator.space
        self.adversarial = self.generator.stochastic if adversarial is None else bool(adversarial)
        self.backbone = backbone if perceptual is not None and self.cfg.perceptual_every > 0 else None
        self.run = RunDirectory(run_dir)
        self.keep = keep_checkpoints

        torch.manual_seed(init_seed)
        self.network = ProxyNetwork.for_space(self.space, preset.network).to(self.device)
        self.optimizer = torch.optim.Adam(self.network.parameters(), lr=self.cfg.lr,
                                          betas=(self.cfg.beta1, self.cfg.beta2), eps=1e-8)
        self.adv = AdversarialTerm(len(self.space), preset.network.res, self.cfg, self.device) if self.adversarial else None
        self.loss = ReconstructionLoss(self.cfg, perceptual.to(self.device) if perceptual is not None else None)
        self.progress = Progress()

        identity = {"generator": self.generator.name, "fingerprint": self.space.fingerprint(),
                    "seed": batches.seed, "res": preset.network.res, "preset": preset.name,
                    "network": preset.network.to_json(), "train": self.cfg.to_json(),
                    "adversarial": self.adversarial, "backbone": self.backbone, "data": batches.identity(),
                    "init_seed": init_seed, "init_from": str(init_from) if init_from else None}
        if init_from:  # before claiming the folder, so a bad source leaves nothing behind
            self._init_from(init_from)
        resuming = self.run.claim(identity, resume) if self.ctx.is_main else resume
        try:
            distributed.barrier(self.ctx)
            latest = list_checkpoints(self.run.checkpoints)
            if resuming and latest:
                self._restore(latest[-1])
            self.held_out = held_out_set(self.generator.name, self.cfg.eval_n, preset.network.res, batches.seed)
            self.model = distributed.wrap(self.network, self.ctx, self.device)
            if self.adv is not None:
                self.adv.distribute(lambda m: distributed.wrap(m, self.ctx, self.device))
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Release the run folder (its lock; the manifest stays). Train no further after this."""
        self.run.close()

    def __enter__(self) -> "Trainer":
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # -- one step -------------------------------------------------------------------------------
    def step(self) -> dict[str, float]:
        """One optimiser step on batch `progress.step`; raises `NonFiniteLossError` before a bad update."""
        step = self.progress.step
        theta, real = self.batches.batch(step, self.cfg.batch, self.ctx.rank, self.ctx.world)
        theta, real = theta.to(self.device), self._fit(real.to(self.device))
        fake = self.model(theta, clamp=False)
        terms = self.loss(fake, real, step)
        total = terms.pop("total")
        if self.adv is not None:
            terms["adversarial"] = self.adv.generator_loss(fake, theta)
            total = total + self.cfg.adversarial_weight * terms["adversarial"]
        if not distributed.all_true(bool(torch.isfinite(total)), self.ctx, self.device):
            raise NonFiniteLossError(
                f"loss is {float(total.detach())} at step {step}; training stopped, the last good checkpoint "
                f"in '{self.run.checkpoints}' is kept")
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        if self.adv is not None:
            terms.update(self.adv.critic_step(fake, real, theta, step))
        self.progress.step += 1
        self.progress.images_seen += self.cfg.batch * self.ctx.world
        return {"loss": float(total.detach()), **{k: float(v.detach()) for k, v in terms.items()}}

    def _fit(self, images: Tensor) -> Tensor:
        """Resize data rendered at another resolution to the network's (area average when shrinking)."""
        res = self.preset.network.res
        if images.shape[-1] == res:
            return images
        return F.interpolate(images, size=(res, res), mode="area" if images.shape[-1] > res else "bilinear")

    # -- the loop -------------------------------------------------------------------------------
    def train(self, steps: int, time_budget: float | None = None, eval_every: int = 500, ckpt_every: int = 1000,
              log_every: int = 10, progress_bar: bool = True) -> Progress:
        """Train until step `steps` (absolute) or `time_budget` seconds of this session have passed.

        The CSV gets a row every `log_every` steps, at every evaluation and checkpoint, and at the
        end, holding each loss term's mean over the steps since the previous row (so a run resumed
        from a checkpoint logs the same rows as an uninterrupted one).
        """
        start, base_wall = time.monotonic(), self.progress.wall_s
        writer = self._tensorboard()
        window: dict[str, list[float]] = {}
        with tqdm(total=steps, initial=self.progress.step, disable=not (progress_bar and self.ctx.is_main),
                  desc=f"train {self.generator.name}", unit="step", dynamic_ncols=True) as bar:
            while self.progress.step < steps:
                if time_budget is not None and time.monotonic() - start >= time_budget:
                    break
                terms = self.step()
                self.progress.wall_s = base_wall + time.monotonic() - start
                bar.update(1)
                bar.set_postfix(loss=f"{terms['loss']:.4f}", l1=f"{terms['l1']:.4f}", refresh=False)
                for k, v in terms.items():
                    window.setdefault(k, []).append(v)
                s = self.progress.step
                if s % log_every == 0 or s % eval_every == 0 or s % ckpt_every == 0:
                    self._log(window, s % eval_every == 0, writer)
                if s % ckpt_every == 0:
                    self.save_checkpoint()
        if window or not self.progress.last_eval or self.progress.last_eval.get("step") != self.progress.step:
            self._log(window, True, writer)
        self.save_checkpoint()
        if writer is not None:
            writer.close()
            tb = self.run.root / "tensorboard"   # written by TensorBoard itself: recorded now
            output_folder.record((p for p in tb.rglob("*") if p.is_file()), (p for p in tb.rglob("*") if p.is_dir()))
        return self.progress

    def _log(self, window: dict[str, list[float]], evaluate: bool, writer: Any) -> None:
        """Write one CSV row: each term's mean over the steps since the last row (then cleared).

        Rows are written at once; those past the last checkpoint are dropped on resume.
        """
        row: dict[str, Any] = {k: sum(v) / len(v) for k, v in window.items()}
        row.update(step=self.progress.step, images_seen=self.progress.images_seen, wall_s=self.progress.wall_s)
        window.clear()
        if evaluate:
            row.update(self._eval_row())
        if not self.ctx.is_main:
            return
        self.run.append_log([row])
        if writer is not None:
            for k, v in row.items():
                if k not in ("step", "images_seen") and isinstance(v, float):
                    writer.add_scalar(k, v, row["images_seen"])

    def _tensorboard(self) -> Any:
        if not self.ctx.is_main:
            return None
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # TensorBoard is optional
            return None
        return SummaryWriter(str(ensure_writable_dir(self.run.root / "tensorboard")))

    # -- evaluation -----------------------------------------------------------------------------
    def evaluate(self) -> tuple[dict[str, float], Tensor]:
        self.network.eval()
        fake = predict(self.network, self.held_out.theta, self.device)
        self.network.train()
        return fidelity(fake, self.held_out.images), fake

    def _eval_row(self) -> dict[str, float]:
        """Evaluate on the held-out set; rank 0 writes the grid and, on improvement, the best weights."""
        figures, fake = self.evaluate()
        figures = {**figures, "step": self.progress.step, "images_seen": self.progress.images_seen,
                   "sample_seed": self.held_out.sample_seed}
        self.progress.last_eval = figures
        if self.ctx.is_main:
            save_png(self.run.grids / f"step_{self.progress.step:09d}.png",
                     comparison_grid(self.held_out.images, fake))
            if figures["l1"] < self.progress.best_l1:
                self.progress.best_l1 = figures["l1"]
                self._write_best()
        return {"eval_l1": figures["l1"], "eval_ssim": figures["ssim"]}

    def card(self) -> dict[str, Any]:
        return make_card(generator=self.generator.name, space=self.space, seed=self.batches.seed,
                         preset=self.preset.name, network=self.preset.network, train=self.cfg,
                         steps=self.progress.step, samples_seen=self.progress.images_seen,
                         wall_time_s=self.progress.wall_s, device=self._device_name(), backbone=self.backbone,
                         fidelity=self.progress.last_eval, data=self.batches.identity())

    def _device_name(self) -> str:
        if self.device.type == "cuda":
            return f"{torch.cuda.get_device_name(self.device)} ×{self.ctx.world}"
        return f"cpu ({torch.get_num_threads()} threads) ×{self.ctx.world}"

    def _write_best(self) -> None:
        card = self.card()
        write_weights(self.run.root / BEST_FILE, prefixed(NET_PREFIX, self.network.state_dict()), card)
        atomic_write_bytes((self.run.root / BEST_FILE).with_suffix(".json"), (json.dumps(card, indent=2) + "\n").encode())

    # -- checkpoints ----------------------------------------------------------------------------
    def save_checkpoint(self) -> None:
        if not self.ctx.is_main:
            distributed.barrier(self.ctx)
            return
        tensors = prefixed(NET_PREFIX, self.network.state_dict())
        state: dict[str, Any] = {"optimizer": self.optimizer.state_dict(), "rng": capture_rng(),
                                 "progress": {"step": self.progress.step, "images_seen": self.progress.images_seen,
                                              "wall_s": self.progress.wall_s, "best_l1": self.progress.best_l1}}
        if self.adv is not None:
            tensors.update(prefixed(CRITIC_PREFIX, self.adv.critic.state_dict()))
            state["critic_optimizer"] = self.adv.optimizer.state_dict()
        save_training_checkpoint(self.run.checkpoints, self.progress.step, tensors, self.card(), state, self.keep)
        distributed.barrier(self.ctx)

    def _restore(self, path) -> None:
        tensors, card, state = load_training_checkpoint(path)
        card_space(card, str(path))
        load_network_state(self.network, tensors, str(path))
        self.optimizer.load_state_dict(state["optimizer"])
        if self.adv is not None:
            self.adv.critic.load_state_dict(unprefixed(CRITIC_PREFIX, tensors))
            self.adv.optimizer.load_state_dict(state["critic_optimizer"])
        p = state["progress"]
        self.progress = Progress(int(p["step"]), int(p["images_seen"]), float(p["wall_s"]), float(p["best_l1"]),
                                 card.get("fidelity"))
        restore_rng(state["rng"])
        if self.ctx.is_main:
            self.run.truncate_log(self.progress.step)

    def _init_from(self, source: str) -> None:
        path = resolve(source)
        tensors, card = read_weights(path)
        space = card_space(card, str(path))
        if space.fingerprint() != self.space.fingerprint():
            raise CheckpointError(f"--init-from '{path}' is a proxy of another parameter space "
                                  f"({card.get('generator')}, {space.fingerprint()})")
        load_network_state(self.network, tensors, str(path))


def with_overrides(cfg: TrainConfig, **overrides: Any) -> TrainConfig:
    """`cfg` with the given fields replaced (None values are left alone)."""
    return replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
