"""Checkpoint files: safetensors weights with the model card inside, and resumable training state.

Weights are never pickled. A weights file carries its model card (JSON) in the safetensors
metadata, so a copied file stays self-describing; a `.json` copy beside shipped models is for
people. Training checkpoints are folders (weights + optimiser/RNG state + meta) written under a
temporary name and renamed into place, so a crash never leaves a half-written checkpoint; the
state file is written with `torch.save` but only ever read back with `weights_only=True`.
"""

from __future__ import annotations

import io
import json
import os
import random
import shutil
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save as safetensors_bytes
from torch import Tensor

from .. import output_folder
from ..errors import CheckpointError
from ..images import atomic_write_bytes, ensure_writable_dir

CARD_KEY = "diffproxy_card"
CARD_FORMAT = "diffproxy-proxy/1"
WEIGHTS_FILE = "weights.safetensors"
STATE_FILE = "state.pt"
STEP_PREFIX = "step_"


# -- weights + model card -----------------------------------------------------------------------
def write_weights(path: str | os.PathLike, tensors: Mapping[str, Tensor], card: Mapping[str, Any]) -> Path:
    """Write tensors and their model card to one safetensors file, atomically."""
    data = {k: v.detach().to("cpu").contiguous() for k, v in tensors.items()}
    atomic_write_bytes(path, safetensors_bytes(data, metadata={CARD_KEY: json.dumps(dict(card))}))
    return Path(path)


def read_card(path: str | os.PathLike) -> dict[str, Any]:
    """The model card stored in a weights file (reads only the header)."""
    with _open(path) as f:
        return _card(path, f.metadata())


def read_weights(path: str | os.PathLike) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """(tensors, model card) of a weights file; truncated, foreign or card-less files raise."""
    with _open(path) as f:
        card = _card(path, f.metadata())
        try:
            tensors = {k: f.get_tensor(k) for k in f.keys()}
        except SafetensorError as e:
            raise CheckpointError(f"'{path}' is corrupt: {e}") from None
    return tensors, card


def _open(path: str | os.PathLike):
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint '{p}' does not exist")
    try:
        return safe_open(str(p), framework="pt")
    except (SafetensorError, OSError) as e:
        raise CheckpointError(f"'{p}' is not a readable safetensors file (truncated or corrupt?): {e}") from None


def _card(path: str | os.PathLike, metadata: Mapping[str, str] | None) -> dict[str, Any]:
    text = (metadata or {}).get(CARD_KEY)
    if text is None:
        raise CheckpointError(f"'{path}' is a safetensors file but not a diffproxy proxy (no model card)")
    try:
        card = json.loads(text)
    except json.JSONDecodeError as e:
        raise CheckpointError(f"'{path}': its model card is not valid JSON ({e})") from None
    if card.get("format") != CARD_FORMAT:
        raise CheckpointError(f"'{path}': model card format {card.get('format')!r}, expected '{CARD_FORMAT}'")
    return card


def prefixed(prefix: str, state: Mapping[str, Tensor]) -> dict[str, Tensor]:
    return {f"{prefix}.{k}": v for k, v in state.items()}


def unprefixed(prefix: str, tensors: Mapping[str, Tensor]) -> dict[str, Tensor]:
    start = prefix + "."
    return {k[len(start):]: v for k, v in tensors.items() if k.startswith(start)}


# -- random number generators -------------------------------------------------------------------
def capture_rng() -> dict[str, Any]:
    """Every RNG a training step might touch, as tensors and plain values (safe for weights_only)."""
    state: dict[str, Any] = {"torch": torch.get_rng_state(), "python": _plain(random.getstate())}
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    state["numpy"] = {"keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                      "has_gauss": int(has_gauss), "cached": float(cached)}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(_tuples(state["python"]))
    n = state["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _plain(x: Any) -> Any:
    return [_plain(v) for v in x] if isinstance(x, (tuple, list)) else x


def _tuples(x: Any) -> Any:
    return tuple(_tuples(v) for v in x) if isinstance(x, list) else x


# -- training checkpoints -----------------------------------------------------------------------
def save_training_checkpoint(root: str | os.PathLike, step: int, tensors: Mapping[str, Tensor],
                             card: Mapping[str, Any], state: Mapping[str, Any], keep: int = 3) -> Path:
    """Write `root/step_<step>/` atomically, then drop all but the newest `keep` checkpoints.

    The files are written in a staging folder (`.step_<step>.<pid>.partial`, not recorded under its
    name) and recorded in the open output folder, if any, once renamed into place."""
    root = ensure_writable_dir(root)
    final = root / f"{STEP_PREFIX}{step:09d}"
    tmp = root / f".{final.name}.{os.getpid()}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    write_weights(tmp / WEIGHTS_FILE, tensors, card)
    buf = io.BytesIO()
    torch.save(dict(state), buf)
    atomic_write_bytes(tmp / STATE_FILE, buf.getvalue())
    output_folder.record([final / WEIGHTS_FILE, final / STATE_FILE], [final])
    if final.exists():  # the same step saved again after a resume: swap, never leave a gap
        old = root / f".old-{final.name}-{os.getpid()}"
        os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old)
    else:
        os.replace(tmp, final)
    for stale in list_checkpoints(root)[:-keep]:
        shutil.rmtree(stale)
        output_folder.forget(stale)
    return final


def list_checkpoints(root: str | os.PathLike) -> list[Path]:
    """Complete checkpoint folders under `root`, oldest first."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir()
                  if p.is_dir() and p.name.startswith(STEP_PREFIX) and (p / WEIGHTS_FILE).is_file()
                  and (p / STATE_FILE).is_file())


def load_training_checkpoint(path: str | os.PathLike) -> tuple[dict[str, Tensor], dict[str, Any], dict[str, Any]]:
    """(tensors, card, state) of a checkpoint folder; the state is unpickled with weights_only=True."""
    path = Path(path)
    tensors, card = read_weights(path / WEIGHTS_FILE)
    try:
        state = torch.load(path / STATE_FILE, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several types for corrupt or unsafe pickles
        raise CheckpointError(f"'{path / STATE_FILE}' cannot be read safely: {e}") from None
    return tensors, card, state
