"""The one Adam loop of the searches: normalised leaves with projection, best-so-far tracking (of the
whole, or per row of batched starts), NaN/Inf safety, step halving, atomic checkpoints and resume
(the optimiser's stages, the proxy inversion and both of the mask fitter's Adam rounds run it)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save as st_save
from ..images import atomic_write_bytes
from ..progress import SILENT, RunProgress
from .history import HistoryRecord, RecordKind, records_from_json, records_to_json
from .interrupts import interrupts_deferred

LossFn = Callable[[], dict[str, torch.Tensor]]
AfterEvaluation = Callable[[int, list[torch.Tensor], dict[str, torch.Tensor]], None]

# Non-finite steps in a row that end a stage. A skipped step leaves the state as it was, so a
# deterministic loss gives the same NaN again; a few in a row tell a lasting one from a passing one.
MAX_SKIPPED_IN_A_ROW = 3


@dataclass
class AdamResult:
    """What an Adam run leaves behind: its losses and history (the best values, if kept, are already
    written into the leaves)."""

    name: str
    best_loss: float
    initial_loss: float
    steps_run: int
    history: list[HistoryRecord] = field(default_factory=list)
    seconds: float = 0.0
    stopped: str = ""             # "", "nan", "interrupted", or what `before_step` returned
    skipped: list[int] = field(default_factory=list)   # steps whose loss or gradient was NaN/Inf
    best_rows: list[float] | None = None   # with `best_per_row`: each row's lowest loss


@dataclass(frozen=True)
class AdamSnapshot:
    """`run_adam`'s resumable state: the leaves, the best leaves and Adam's moments (`tensors`), the
    step, losses and history (`meta`, JSON-able)."""

    tensors: dict[str, torch.Tensor]
    meta: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """Exact in JSON: a float32 or float64 value survives the round trip through a Python float."""
        return {"meta": self.meta, "tensors": {k: {"dtype": str(t.dtype).removeprefix("torch."),
                                                   "shape": list(t.shape), "values": t.reshape(-1).tolist()}
                                               for k, t in self.tensors.items()}}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> AdamSnapshot:
        tensors = {k: torch.tensor(v["values"], dtype=getattr(torch, v["dtype"])).reshape(v["shape"])
                   for k, v in doc["tensors"].items()}
        return cls(tensors, doc["meta"])


class AdamStore(Protocol):
    """Where `run_adam` keeps its snapshot, and when: `due(step)` is asked after each update (before
    the snapshot is built, so a store that is rarely due costs nothing in between)."""

    def load(self) -> AdamSnapshot | None: ...

    def due(self, step: int) -> bool: ...

    def save(self, snapshot: AdamSnapshot) -> None: ...


@dataclass(frozen=True)
class FileStore:
    """A safetensors file of its own, rewritten atomically every `every` steps (the optimiser's stages)."""

    path: Path
    every: int = 25

    def load(self) -> AdamSnapshot | None:
        if not self.path.exists():
            return None
        with safe_open(str(self.path), framework="pt") as f:
            meta = json.loads(f.metadata()["meta"])
        return AdamSnapshot(load_file(str(self.path)), meta)

    def due(self, step: int) -> bool:
        return step % self.every == 0

    def save(self, snapshot: AdamSnapshot) -> None:
        atomic_write_bytes(self.path, st_save(snapshot.tensors, metadata={"meta": json.dumps(snapshot.meta)}))


def _snapshot(leaves: Sequence[torch.Tensor], best: Sequence[torch.Tensor], opt: torch.optim.Optimizer,
              meta: dict) -> AdamSnapshot:
    tensors = {f"leaf{i}": t.detach().cpu().contiguous() for i, t in enumerate(leaves)}
    tensors |= {f"best{i}": t.detach().cpu().contiguous() for i, t in enumerate(best)}
    state = opt.state_dict()
    for i, s in state["state"].items():
        for k, v in s.items():
            if torch.is_tensor(v):
                tensors[f"opt.{i}.{k}"] = v.detach().cpu().reshape(-1).clone() if v.ndim == 0 else v.detach().cpu().contiguous()
    return AdamSnapshot(tensors, {**meta, "param_groups": state["param_groups"]})


def _restore(snapshot: AdamSnapshot, leaves: Sequence[torch.Tensor], best: list[torch.Tensor],
             opt: torch.optim.Optimizer) -> dict:
    tensors, meta = snapshot.tensors, snapshot.meta
    with torch.no_grad():
        for i, t in enumerate(leaves):
            t.copy_(tensors[f"leaf{i}"].to(t))
            best[i].copy_(tensors[f"best{i}"].to(t))
    state = {"state": {}, "param_groups": meta["param_groups"]}
    for key, v in tensors.items():
        if key.startswith("opt."):
            _, i, k = key.split(".", 2)
            state["state"].setdefault(int(i), {})[k] = v.reshape(()) if k == "step" else v
    opt.load_state_dict(state)
    return meta


def run_adam(name: str, leaves: Sequence[torch.Tensor], loss_fn: LossFn, project: Callable[[], None],
             steps: int, lr: float | Sequence[float], halve_every: int | None = None,
             checkpoint: AdamStore | None = None,
             progress: RunProgress = SILENT, keep_best: bool = True,
             mask_gradients: Callable[[], None] | None = None, best_per_row: bool = False,
             before_step: Callable[[int], str | None] | None = None,
             after_evaluation: AfterEvaluation | None = None, *, kind: RecordKind) -> AdamResult:
    """Minimise `loss_fn()["total"]` over `leaves` with Adam (β = 0.9, 0.999).

    `lr` is one rate for every leaf or one per leaf. `project` clamps the leaves back into [0, 1]
    after each step. The best leaves seen are written back at the end (`keep_best`; otherwise the
    leaves keep their last values). `mask_gradients`, if given, edits the leaves' gradients after
    each backward pass (the inversion zeroes the columns its space fixes). A step whose loss or
    gradient holds NaN/Inf is skipped (neither the leaves nor Adam's moments see it) and listed in
    `skipped`; `MAX_SKIPPED_IN_A_ROW` of them in a row stop the stage ("nan") with the best state.
    If `checkpoint` (an `AdamStore`: a `FileStore`, or one that saves with its caller's progress)
    holds a snapshot the stage resumes from it; the snapshot is saved when the store is due after an
    update, and on Ctrl-C before the interrupt is re-raised. Each evaluation is one unit
    of `progress`.

    Batched starts (`best_per_row`): every leaf's first dimension is a start, `loss_fn()["rows"]`
    their losses ([B], summing to "total"), and the best is kept per row (`best_rows`). Why: the
    mask fitter refines several starts at once and keeps each one's best, not the best sum.
    `before_step(step)` may end the run before an evaluation by returning why (a time budget);
    `after_evaluation(step, best, losses)` sees every finite evaluation with the best leaves so far.
    `kind` is what `loss_fn` renders through (the caller knows: a proxy, an exact torch generator or
    the real ones), written into every history record.
    """
    leaves = [t for t in leaves]
    groups = ([{"params": leaves, "lr": float(lr)}] if isinstance(lr, (int, float))
              else [{"params": [t], "lr": float(r)} for t, r in zip(leaves, lr, strict=True)])
    rates = [g["lr"] for g in groups]
    t0 = time.perf_counter()
    opt = torch.optim.Adam(groups, betas=(0.9, 0.999))
    best = [t.detach().clone() for t in leaves]
    start, history, best_loss, initial = 0, [], math.inf, math.nan
    best_rows = torch.full((len(leaves[0]),), math.inf, dtype=torch.float64) if best_per_row else None

    def meta(at: int) -> dict:
        """The state before step `at` runs: after a Ctrl-C inside step `at` its record is left out, as
        the resumed loop runs that step again."""
        done = [h for h in history if h.step < at]
        return {"step": at, "history": records_to_json(done), "best_loss": best_loss, "initial_loss": initial,
                **({} if best_rows is None else {"best_rows": best_rows.tolist()})}

    if checkpoint is not None and (snapshot := checkpoint.load()) is not None:
        saved = _restore(snapshot, leaves, best, opt)
        start, best_loss, initial = saved["step"], saved["best_loss"], saved["initial_loss"]
        history = records_from_json(saved["history"])
        if best_rows is not None:
            best_rows = torch.tensor(saved["best_rows"], dtype=torch.float64)
    stopped = ""
    skipped: list[int] = []
    progress.update(start)
    step = resume_at = start
    try:
        for step in range(start, steps + 1):
            resume_at = step
            if halve_every:
                for g, r in zip(opt.param_groups, rates):
                    g["lr"] = r * 0.5 ** (step // halve_every)
            if before_step is not None and (reason := before_step(step)):
                stopped = reason
                break
            opt.zero_grad(set_to_none=True)
            losses = loss_fn()
            total = losses["total"]
            value = float(total.detach())
            if not math.isfinite(value):
                if _skip(skipped, step):
                    stopped = "nan"
                    break
                continue
            if step == 0 or math.isnan(initial):
                initial = value
            terms = {k: float(v.detach()) for k, v in losses.items() if k != "total" and v.ndim == 0}
            history.append(HistoryRecord(step, time.perf_counter() - t0, value, phase=name, kind=kind, terms=terms))
            if best_rows is not None:
                rows = losses["rows"].detach().double().cpu()
                better = rows < best_rows
                best_rows[better] = rows[better]
                best_loss = min(best_loss, value)
                for b, t in zip(best, leaves):
                    b[better.to(b.device)] = t.detach()[better.to(t.device)]
            elif value < best_loss:
                best_loss = value
                for b, t in zip(best, leaves):
                    b.copy_(t.detach())
            progress.update(1, loss=value, best=best_loss)
            if after_evaluation is not None:
                after_evaluation(step, best, losses)
            if step == steps:          # the last evaluation scores the final state; no more update
                break
            total.backward()
            if mask_gradients is not None:
                mask_gradients()
            if any(t.grad is not None and not torch.isfinite(t.grad).all() for t in leaves):
                opt.zero_grad(set_to_none=True)
                if _skip(skipped, step):
                    stopped = "nan"
                    break
                continue
            with interrupts_deferred():   # a Ctrl-C sees the state before this update or after it, never half
                opt.step()
                with torch.no_grad():
                    project()
                resume_at = step + 1
            if checkpoint is not None and checkpoint.due(step + 1):
                checkpoint.save(_snapshot(leaves, best, opt, meta(step + 1)))
    except KeyboardInterrupt:
        stopped = "interrupted"
        if checkpoint is not None:
            checkpoint.save(_snapshot(leaves, best, opt, meta(resume_at)))
        raise
    finally:
        if keep_best and best_loss < math.inf:
            with torch.no_grad():
                for b, t in zip(best, leaves):
                    t.copy_(b)
    return AdamResult(name, best_loss, initial, step, history, time.perf_counter() - t0, stopped, skipped,
                      None if best_rows is None else best_rows.tolist())


def _skip(skipped: list[int], step: int) -> bool:
    """Record a skipped step; True when it ends a run of `MAX_SKIPPED_IN_A_ROW` in a row."""
    skipped.append(step)
    run = skipped[-MAX_SKIPPED_IN_A_ROW:]
    return len(run) == MAX_SKIPPED_IN_A_ROW and run[-1] - run[0] == MAX_SKIPPED_IN_A_ROW - 1
