"""The items of a batch: one (photo, graph) pair each, its run folder, its share of the machines and
how far its run got.

The item list is a pure function of the photos and graphs given (folders expand to their images,
sorted), so every machine of a sharded batch computes the same list and `--shard i/n` takes every
n-th item from the i-th: no coordination, and a rerun of a shard skips what that shard finished.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Sequence

from ..errors import DiffproxyError
from ..graph import AUTO, resolve_graph_path
from ..optimize.outputs import read_result
from ..optimize.presets import OptimizePreset, get_preset
from ..optimize.run import PRESET_SETTINGS
from ..output_folder import safe_name
from ..search.run_dir import STATE_FILE

PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".bmp")


class ItemState(Enum):
    NEW = "new"            # no run folder yet
    PARTIAL = "partial"    # a run folder from an interrupted or killed run: it resumes
    DONE = "done"          # finished with this method, preset (and its settings) and seed: skipped


@dataclass(frozen=True)
class BatchItem:
    photo: Path
    graph: str             # as given: a bundled example's name or a graph file's path
    folder: Path           # the item's run folder, under the batch's output folder

    @property
    def name(self) -> str:
        return self.folder.name


def expand_photos(photos: Sequence[str | os.PathLike]) -> list[Path]:
    """Files as given; a folder stands for the photos directly in it, sorted by name."""
    out: list[Path] = []
    for p in map(Path, photos):
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in PHOTO_SUFFIXES and f.is_file())
            if not found:
                raise DiffproxyError(f"photo folder '{p}' holds no images ({', '.join(PHOTO_SUFFIXES)})")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise DiffproxyError(f"photo '{p}' does not exist")
    return out


def batch_items(photos: Sequence[str | os.PathLike], graphs: Sequence[str], out: str | os.PathLike) -> list[BatchItem]:
    """Every (photo, graph) pair, photo-major, each with its folder `OUT/<photo stem>--<graph stem>`."""
    if not graphs:
        raise DiffproxyError("--graphs needs at least one graph name or path")
    items, seen = [], {}
    stems = {graph: graph if graph == AUTO else resolve_graph_path(graph).stem for graph in graphs}
    for photo in expand_photos(photos):
        for graph in graphs:
            name = safe_name(f"{photo.stem}--{stems[graph]}", "item")
            if name in seen:
                raise DiffproxyError(f"photos '{seen[name]}' and '{photo}' would share the run folder '{name}' "
                                     f"(same file name): rename one or run them in separate batches")
            seen[name] = photo
            items.append(BatchItem(photo, graph, Path(out) / name))
    return items


def parse_shard(text: str) -> tuple[int, int]:
    """'i/n' (0 ≤ i < n) → (i, n)."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if not m or not int(m[1]) < int(m[2]):
        raise DiffproxyError(f"--shard expects i/n with 0 ≤ i < n (e.g. 0/4), got '{text}'")
    return int(m[1]), int(m[2])


def shard(items: Sequence[BatchItem], index: int, count: int) -> list[BatchItem]:
    """Items index, index + count, index + 2·count, …: shards of equal size, ±1."""
    return list(items[index::count])


def item_state(item: BatchItem, method: str, preset: str | OptimizePreset, seed: int) -> ItemState:
    """DONE only when the folder's run finished with the same method, preset (name and settings,
    e.g. `--colour-weight`) and seed; a folder holding another run counts as PARTIAL, so resuming it
    fails with the run folder's own error."""
    preset = get_preset(preset)
    state = item.folder / STATE_FILE
    if not state.exists():
        return ItemState.NEW
    try:
        key = json.loads(state.read_text()).get("key", {})
    except (OSError, json.JSONDecodeError):
        return ItemState.PARTIAL
    status = (read_result(item.folder) or {}).get("status")
    same = ((key.get("method"), key.get("preset"), key.get(PRESET_SETTINGS), key.get("seed"))
            == (method, preset.name, preset.digest(), seed))
    return ItemState.DONE if same and status == "complete" else ItemState.PARTIAL
