"""The run folder: what run it holds, which stages are done, and the graph after each stage.

A folder holding another run is refused unless the caller resumes the same run or forces a fresh
start; completed stages are skipped on resume and the stage in progress continues from its
checkpoint.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from ..errors import DiffproxyError
from ..graph import Graph, graph_from_json, save_graph
from ..images import atomic_write_bytes, ensure_writable_dir


def run_key(graph: Graph, target_source: str, method: str, preset: str, seed: int) -> dict[str, Any]:
    """What identifies a run: the graph's content, the target, the method, preset and seed."""
    digest = hashlib.sha256(json.dumps(graph.to_json(), sort_keys=True).encode()).hexdigest()[:16]
    return {"graph": digest, "target": target_source, "method": method, "preset": preset, "seed": seed}


class RunDir:
    def __init__(self, path: str | Path, key: dict[str, Any], resume: bool, force: bool):
        self.path = Path(path)
        self.key = key
        state_file = self.path / "run.json"
        if state_file.exists():
            try:
                old = json.loads(state_file.read_text())
            except (OSError, json.JSONDecodeError) as e:
                raise DiffproxyError(f"output folder '{self.path}' has an unreadable run.json ({e}); use --force") from None
            if force:
                shutil.rmtree(self.path)
            elif not resume:
                raise DiffproxyError(f"output folder '{self.path}' already holds a run "
                                     f"({old.get('key', {}).get('method')}); use --resume to continue it "
                                     f"or --force to start over")
            elif old.get("key") != key:
                diff = [k for k in key if old.get("key", {}).get(k) != key[k]]
                raise DiffproxyError(f"cannot resume '{self.path}': it holds a different run (differs in "
                                     f"{', '.join(diff)}); use --force to start over")
        elif self.path.exists() and any(self.path.iterdir()) and not force:
            raise DiffproxyError(f"output folder '{self.path}' is not empty and holds no run; "
                                 f"choose another folder or use --force")
        ensure_writable_dir(self.path)
        self.state = json.loads(state_file.read_text()) if state_file.exists() else {"key": key, "completed": []}
        self._write_state()

    def _write_state(self) -> None:
        atomic_write_bytes(self.path / "run.json", json.dumps(self.state, indent=2).encode())

    def checkpoint(self, stage: str) -> Path:
        return ensure_writable_dir(self.path / "checkpoints") / f"{stage}.safetensors"

    def done(self, stage: str) -> dict[str, Any] | None:
        """The saved summary of a completed stage, or None."""
        return next((s for s in self.state["completed"] if s["stage"] == stage), None)

    def complete(self, stage: str, graph: Graph, summary: dict[str, Any]) -> None:
        """Record a finished stage with the graph as it left it (atomically)."""
        save_graph(graph, ensure_writable_dir(self.path / "stages") / f"{stage}.json")
        self.state["completed"].append({"stage": stage, **summary})
        self._write_state()
        ckpt = self.path / "checkpoints" / f"{stage}.safetensors"
        if ckpt.exists():
            ckpt.unlink()

    def stage_graph(self, stage: str) -> Graph:
        path = self.path / "stages" / f"{stage}.json"
        return graph_from_json(json.loads(path.read_text()), source=str(path))

    def set(self, **fields: Any) -> None:
        self.state.update(fields)
        self._write_state()
