"""The run folder of a resumable search: what run it holds, which stages are done, and each finished
stage's document (the optimiser's: the graph as the stage left it).

A folder holding another run is refused unless the caller resumes the same run or forces a fresh
start (which removes only the files diffproxy wrote there); completed stages are skipped on resume
and the stage in progress continues from its checkpoint.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..errors import DiffproxyError
from ..images import atomic_write_bytes, ensure_writable_dir
from ..output_folder import open_folder

STATE_FILE = "run.json"


class RunDir:
    """A run's folder: its state file `run.json`, stage graphs and checkpoints, in an `OutputFolder`.

    `run.json` is first written with the first checkpoint or completed stage, so a run that fails
    before any work leaves nothing that blocks the folder. `close()` releases the folder's lock.
    """

    def __init__(self, path: str | Path, key: dict[str, Any], resume: bool, force: bool, kind: str = "optimize"):
        self.path = Path(path)
        self.key = key
        self.folder = open_folder(self.path, kind)
        try:
            old = self._previous(resume, force)
        except BaseException:
            self.folder.close()
            raise
        self.state = old if old is not None else {"key": key, "completed": []}
        self._written = old is not None

    def _previous(self, resume: bool, force: bool) -> dict[str, Any] | None:
        """The state of the run to continue, or None after making the folder this run's."""
        folder, state_file = self.folder, self.path / STATE_FILE
        if theirs := folder.other_owner():
            if not force:
                raise DiffproxyError(f"output folder '{self.path}' holds the output of `diffproxy {theirs}`; "
                                     f"choose another folder or use --force to replace it")
            folder.clear()
        old = None
        if STATE_FILE in folder.files and state_file.exists():
            try:
                old = json.loads(state_file.read_text())
            except (OSError, json.JSONDecodeError) as e:
                if not force:
                    raise DiffproxyError(f"output folder '{self.path}' has an unreadable {STATE_FILE} ({e}); "
                                         f"use --force to start over") from None
        if old is not None and not force:
            if not resume:
                raise DiffproxyError(f"output folder '{self.path}' already holds a run "
                                     f"({old.get('key', {}).get('method')}); use --resume to continue it "
                                     f"or --force to start over")
            theirs = old.get("key", {})
            if theirs.get("target") != self.key.get("target"):
                raise DiffproxyError(f"cannot resume '{self.path}': the target's content changed since the run "
                                     f"started (SHA-256 {str(theirs.get('target'))[:12]}… then, "
                                     f"{str(self.key.get('target'))[:12]}… now); use --force to start over")
            if theirs != self.key:
                diff = [k for k in self.key if theirs.get(k) != self.key[k]]
                raise DiffproxyError(f"cannot resume '{self.path}': it holds a different run (differs in "
                                     f"{', '.join(diff)}); use --force to start over")
            return old
        folder.clear()   # --force, or files of ours without a run state (a start that failed): ours to drop
        if folder.foreign() and not force:
            raise DiffproxyError(f"output folder '{self.path}' is not empty and was not written by diffproxy "
                                 f"({folder.describe_foreign()}); choose another folder, or use --force to "
                                 f"write beside those files (they are kept)")
        folder.claim()
        return None

    def close(self) -> None:
        self.folder.close()

    def _write_state(self) -> None:
        atomic_write_bytes(self.path / STATE_FILE, json.dumps(self.state, indent=2).encode())
        self._written = True

    def checkpoint(self, stage: str) -> Path:
        """Where `stage` keeps its checkpoint; the run's state is on disk before any checkpoint is."""
        if not self._written:
            self._write_state()
        return ensure_writable_dir(self.path / "checkpoints") / f"{stage}.safetensors"

    def done(self, stage: str) -> dict[str, Any] | None:
        """The saved summary of a completed stage, or None."""
        return next((s for s in self.state["completed"] if s["stage"] == stage), None)

    def complete(self, stage: str, summary: dict[str, Any], document: dict[str, Any]) -> None:
        """Record a finished stage with its summary and the document it left (`stage_path`), atomically."""
        text = json.dumps(document, indent=2, ensure_ascii=False) + "\n"
        ensure_writable_dir(self.path / "stages")
        atomic_write_bytes(self.stage_path(stage), text.encode("utf-8"))
        self.state["completed"].append({"stage": stage, **summary})
        self._write_state()
        ckpt = self.path / "checkpoints" / f"{stage}.safetensors"
        if ckpt.exists():
            ckpt.unlink()

    def stage_path(self, stage: str) -> Path:
        """Where a finished stage's document is kept."""
        return self.path / "stages" / f"{stage}.json"

    def stage_document(self, stage: str) -> Any:
        return json.loads(self.stage_path(stage).read_text())

    def set(self, **fields: Any) -> None:
        self.state.update(fields)
        self._write_state()
