"""A training run's folder: its identity, checkpoints, loss log, comparison grids and best weights.

RUN_DIR/run.json records what the run is (generator, parameter-space fingerprint, generator seed,
preset, architecture, recipe, data, backbone). A folder that holds another run is refused, and so
is one that holds this run without `resume`, so nothing is overwritten by accident.

The folder is an `OutputFolder` (`output_folder`) from `claim` to `close`: one writer at a time
(its lock), every file recorded in its manifest. A file diffproxy did not write makes it refused;
the files of a run started before the manifest existed are recognised by name and recorded.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

from .. import output_folder
from ..errors import CheckpointError
from ..images import atomic_write_bytes
from ..output_folder import OutputFolder, open_folder
from .config import NetworkConfig

IDENTITY_FILE = "run.json"
LOG_FILE = "log.csv"
LOG_COLUMNS = ("step", "images_seen", "wall_s", "loss", "l1", "feature", "style", "adversarial", "critic",
               "r1", "eval_l1", "eval_ssim")
# Differences in these keys mean another run; `data` may differ in where shards live, not in kind.
IDENTITY_KEYS = ("generator", "fingerprint", "seed", "preset", "network", "train", "adversarial", "backbone")
KIND = "train"
RUN_FILES = (IDENTITY_FILE, LOG_FILE, "best.safetensors", "best.json")
RUN_FOLDERS = ("checkpoints", "grids", "tensorboard")
"""What a run folder holds: how a run's files are recognised in a folder without a manifest."""


class RunDirectory:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.folder: OutputFolder | None = None

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def grids(self) -> Path:
        return self.root / "grids"

    @property
    def log(self) -> Path:
        return self.root / LOG_FILE

    def identity(self) -> dict[str, Any] | None:
        p = self.root / IDENTITY_FILE
        if not p.is_file():
            return None
        try:
            return json.loads(p.read_text())
        except json.JSONDecodeError as e:
            raise CheckpointError(f"'{p}' is not valid JSON ({e}); it is not a usable run folder") from None

    def claim(self, identity: Mapping[str, Any], resume: bool) -> bool:
        """Take (and lock) the folder for this run; True when there is an earlier part of it to resume.

        Refuses a folder in use by another process, one holding another command's output or files
        diffproxy did not write, a different run, and this run unless `resume`. `close()` releases it.
        """
        self.close()
        folder = open_folder(self.root, KIND)
        try:
            resuming = self._claim(folder, identity, resume)
        except BaseException:
            folder.close()
            raise
        self.folder = folder
        return resuming

    def close(self) -> None:
        """Release the folder's lock (the manifest stays)."""
        if self.folder is not None:
            self.folder.close()
            self.folder = None

    def _claim(self, folder: OutputFolder, identity: Mapping[str, Any], resume: bool) -> bool:
        if theirs := folder.other_owner():
            raise CheckpointError(f"run folder '{self.root}' holds the output of `diffproxy {theirs}`; "
                                  "choose another folder")
        stored = self.identity()
        if stored is None:
            if not folder.is_empty():
                raise CheckpointError(f"run folder '{self.root}' is not empty and holds no {IDENTITY_FILE}; "
                                      "choose another folder")
            folder.claim()
            atomic_write_bytes(self.root / IDENTITY_FILE, (json.dumps(dict(identity), indent=2) + "\n").encode())
            return False
        if folder.owner is None:   # a run started before manifests: its files are known by name
            self._adopt(folder)
        foreign = folder.foreign()
        if foreign:
            raise CheckpointError(f"run folder '{self.root}' holds files diffproxy did not write "
                                  f"({folder.describe_foreign()}); move them away or choose another folder")
        if isinstance(stored.get("network"), Mapping):  # older spellings of a field compare by meaning
            stored = {**stored, "network": NetworkConfig.from_json(stored["network"]).to_json()}
        diffs = [k for k in IDENTITY_KEYS if stored.get(k) != identity.get(k)]
        if stored.get("data", {}).get("kind") != identity.get("data", {}).get("kind"):
            diffs.append("data")
        if diffs:
            detail = "; ".join(f"{k}: stored {stored.get(k)!r}, asked {identity.get(k)!r}" for k in diffs[:3])
            raise CheckpointError(f"run folder '{self.root}' holds a different run ({detail}); "
                                  "use another folder")
        if not resume:
            raise CheckpointError(f"run folder '{self.root}' already holds this run; pass --resume to continue it "
                                  "or choose another folder")
        folder.claim()
        return True

    def _adopt(self, folder: OutputFolder) -> None:
        """Record the files and folders of a run written before the manifest existed."""
        files = [self.root / n for n in RUN_FILES if (self.root / n).is_file()]
        dirs = []
        for name in RUN_FOLDERS:
            top = self.root / name
            if top.is_dir() and not top.is_symlink():
                dirs += [top, *(p for p in top.rglob("*") if p.is_dir())]
                files += [p for p in top.rglob("*") if p.is_file()]
        folder.record(files, dirs)

    def append_log(self, rows: Sequence[Mapping[str, Any]]) -> None:
        output_folder.before_write(self.log)   # appended to in place: recorded (or refused) first
        new = not self.log.is_file()
        with self.log.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=LOG_COLUMNS, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerows(_formatted(r) for r in rows)

    def truncate_log(self, step: int) -> None:
        """Drop log rows after `step` (written after the checkpoint a resume starts from)."""
        if not self.log.is_file():
            return
        with self.log.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["step"]) <= step]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=LOG_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_bytes(self.log, buf.getvalue().encode())

    def read_log(self) -> list[dict[str, str]]:
        if not self.log.is_file():
            return []
        with self.log.open(newline="") as f:
            return list(csv.DictReader(f))


def _formatted(row: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}
