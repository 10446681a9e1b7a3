"""Running a batch: each item an ordinary optimisation into its own run folder, in this process or
in `jobs` worker processes of one torch thread each, the gallery rewritten as items finish.

Resumable item by item: a finished item is skipped, any other run folder is resumed by the
optimiser's own `resume` (completed stages skipped, the stage in progress continued from its
checkpoint), and an item whose folder holds a different run fails with the run folder's error
while the others go on.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, Sequence, get_args

from tqdm import tqdm

from ..errors import DiffproxyError
from ..optimize.presets import OptimizePreset, get_preset
from ..perceptual import Backbone
from .gallery import Gallery
from .items import AUTO, BatchItem, ItemState, item_state


Outcome = Literal["finished", "resumed", "skipped", "failed"]
OUTCOMES: tuple[str, ...] = get_args(Outcome)


@dataclass
class ItemOutcome:
    """What became of one item in this session: "skipped" (finished before), "finished" (run from
    the start), "resumed" (continued from an earlier session's folder) or "failed" (`error`)."""

    item: str
    photo: str
    graph: str
    state: Outcome
    seconds: float = 0.0
    error: str = ""
    final_loss: dict[str, float] = field(default_factory=dict)
    report: str = ""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


#: The perceptual backbone per device, built once per process and only when an item needs it (it
#: takes seconds; a rerun that skips every item should not). Forked workers inherit it, so a caller
#: that already holds one (a test session, a notebook) may put it here for `diffproxy batch` to use.
BACKBONES: dict[str, Backbone] = {}


def _backbone(device: str) -> Backbone:
    """`BACKBONES[device]`, built on first use."""
    if device not in BACKBONES:
        from ..perceptual import load_backbone

        BACKBONES[device] = load_backbone("auto", device=device)
    return BACKBONES[device]


def run_item(item: BatchItem, method: str, preset: OptimizePreset, seed: int, device: str,
             backbone: Backbone | None = None) -> ItemOutcome:
    """One item: skipped when done, else optimised (resuming what its folder holds)."""
    from ..optimize import run

    state = item_state(item, method, preset, seed)
    base = dict(item=item.name, photo=str(item.photo), graph=item.graph, report=str(item.folder / "report.html"))
    if state is ItemState.DONE:
        return ItemOutcome(**base, state="skipped")
    t0 = time.perf_counter()
    backbone = backbone or _backbone(device)
    try:
        graph = _chosen_graph(item, preset, seed, device, backbone) if item.graph == AUTO else item.graph
        result = run(graph, item.photo, preset=preset, method=method, out_dir=item.folder, seed=seed,
                     device=device, resume=True, progress=False, backbone=backbone)
    except DiffproxyError as e:
        return ItemOutcome(**base, state="failed", seconds=time.perf_counter() - t0, error=str(e))
    return ItemOutcome(**base, state="resumed" if state is ItemState.PARTIAL else "finished",
                       seconds=time.perf_counter() - t0, final_loss=result.final_loss)


def _chosen_graph(item: BatchItem, preset: OptimizePreset, seed: int, device: str, backbone: Backbone) -> str:
    """An `auto` item's graph: the best of the bundled examples for its photo, ranked once and
    stored beside its run folder (`<item>.ranking.json`), so a resumed item keeps its choice."""
    from ..graph import example_names
    from ..optimize.graph_choice import ranked

    ranking = ranked(item.folder.with_name(f"{item.name}.ranking.json"), item.photo, example_names(),
                     preset, backbone, seed, device, progress=False, reuse=True)
    return ranking[0].source


def _init_worker() -> None:
    """One torch thread per worker: `jobs` workers share the machine's cores."""
    import torch

    torch.set_num_threads(1)


def _context(device: str) -> multiprocessing.context.BaseContext:
    """fork on a CPU run where the platform has it (a worker starts with the modules already imported,
    in milliseconds rather than the seconds of importing torch again); spawn for CUDA, whose state
    a forked child cannot use."""
    if device == "cpu" and "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def run_batch(items: Sequence[BatchItem], all_items: Sequence[BatchItem], out: str | Path, method: str,
              preset: str | OptimizePreset, seed: int = 0, device: str = "cpu", jobs: int = 1,
              progress: bool = True, backbone: Backbone | None = None) -> list[ItemOutcome]:
    """Run `items` (this shard's) and keep `out/index.html` showing `all_items` (the whole batch's)."""
    preset = get_preset(preset)
    if jobs < 1:
        raise DiffproxyError(f"--jobs must be ≥ 1, got {jobs}")
    gallery = Gallery(out, all_items)
    gallery.write()
    bar = tqdm(total=len(items), desc="batch", unit="item", disable=not progress, dynamic_ncols=True)
    outcomes: list[ItemOutcome] = []

    def record(outcome: ItemOutcome) -> None:
        outcomes.append(outcome)
        gallery.refresh()
        bar.set_postfix_str(f"{outcome.item}: {outcome.state}", refresh=False)
        bar.update()

    try:
        if jobs == 1:
            for item in items:
                record(run_item(item, method, preset, seed, device, backbone))
        else:
            with ProcessPoolExecutor(jobs, mp_context=_context(device), initializer=_init_worker) as pool:
                futures = [pool.submit(run_item, item, method, preset, seed, device) for item in items]
                try:
                    for future in as_completed(futures):
                        record(future.result())
                except BaseException:
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
    finally:
        bar.close()
        gallery.refresh()
    order = {item.name: i for i, item in enumerate(items)}
    return sorted(outcomes, key=lambda o: order[o.item])
