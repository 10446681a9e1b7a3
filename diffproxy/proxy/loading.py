"""Loading a trained proxy as a frozen module, and exporting a run's best weights as a shipped model.

`load("brick")` finds diffproxy/models/brick.safetensors; `load(path)` takes a weights file, a
training checkpoint folder or a run folder (its best weights).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

import torch
from torch import Tensor, nn

from ..checksum import sha256_file
from ..errors import CheckpointError, ParamError
from ..images import atomic_write_bytes
from ..params import ParamSpace
from .card import card_network, card_space
from .checkpoint import WEIGHTS_FILE, prefixed, read_weights, unprefixed, write_weights
from .network import ProxyNetwork

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
BEST_FILE = "best.safetensors"
CARD_SHA256 = "weights_sha256"   # the model card JSON's checksum of the weights file beside it
NET_PREFIX = "net"


class FrozenProxy(nn.Module):
    """Ĝ(θ): normalised θ [B, P] → image [B, 1, R, R] in [0, 1]; deterministic, no trainable weights.

    Gradients flow to θ only, which is how the optimiser uses it.
    """

    def __init__(self, network: ProxyNetwork, space: ParamSpace, card: Mapping[str, Any]) -> None:
        super().__init__()
        self.network = network.eval().requires_grad_(False)
        self.space, self.card = space, dict(card)
        self.generator: str = card["generator"]
        self.seed: int = int(card["seed"])
        self.res: int = network.res
        self.eval()

    def forward(self, theta: Tensor) -> Tensor:
        if theta.ndim != 2 or theta.shape[1] != len(self.space):
            raise ParamError(f"proxy '{self.generator}' expects θ of shape [B, {len(self.space)}] "
                             f"({', '.join(self.space.names)}), got {list(theta.shape)}")
        weight = self.network.mapping.embed.weight
        return self.network(theta.to(device=weight.device, dtype=weight.dtype))

    def train(self, mode: bool = True) -> "FrozenProxy":
        return super().train(False)  # frozen: never switch back to training mode


def resolve(name_or_path: str | os.PathLike) -> Path:
    """The weights file a name or path refers to, or a `CheckpointError` saying what was looked for."""
    p = Path(name_or_path)
    if p.is_dir():
        for candidate in (p / BEST_FILE, p / WEIGHTS_FILE):
            if candidate.is_file():
                return candidate
        raise CheckpointError(f"folder '{p}' holds no {BEST_FILE} (run) or {WEIGHTS_FILE} (checkpoint)")
    if p.is_file():
        return p
    shipped = MODELS_DIR / f"{name_or_path}.safetensors"
    if shipped.is_file():
        return shipped
    known = sorted(f.stem for f in MODELS_DIR.glob("*.safetensors")) if MODELS_DIR.is_dir() else []
    raise CheckpointError(f"no proxy '{name_or_path}': not a file or folder, and no shipped model of that name "
                          f"(shipped: {', '.join(known) or 'none'})")


def network_from_weights(tensors: Mapping[str, Tensor], card: Mapping[str, Any], where: str,
                         space: ParamSpace) -> ProxyNetwork:
    """Rebuild the architecture named in the card and load its weights (strictly)."""
    network = ProxyNetwork.for_space(space, card_network(card, where))
    load_network_state(network, tensors, where)
    return network


def load_network_state(network: ProxyNetwork, tensors: Mapping[str, Tensor], where: str) -> None:
    """Load the `net.` tensors into `network` strictly; a mismatch names the file and the first culprits."""
    try:
        network.load_state_dict(unprefixed(NET_PREFIX, tensors), strict=True)
    except RuntimeError as e:
        detail = " ".join(str(e).split())[:300]
        raise CheckpointError(f"'{where}': its weights do not fit the expected architecture ({detail})") from None


def verify_weights(path: Path) -> None:
    """Check a weights file against the SHA-256 in the model card beside it (`<name>.json`), if any.

    Why: flipped bytes inside a tensor still parse, and the proxy would silently render garbage.
    """
    card_path = path.with_suffix(".json")
    if not card_path.is_file():
        return
    try:
        expected = json.loads(card_path.read_text()).get(CARD_SHA256)
    except (OSError, ValueError, AttributeError) as e:
        raise CheckpointError(f"model card '{card_path}' cannot be read ({e})") from None
    if expected is not None and sha256_file(path) != expected:
        raise CheckpointError(f"'{path}' is corrupt: its SHA-256 differs from the one in its model card "
                              f"'{card_path.name}' (reinstall or re-export the proxy)")


def load(name_or_path: str | os.PathLike, device: str | torch.device = "cpu") -> FrozenProxy:
    """A frozen proxy from a shipped model name, a weights file, a checkpoint folder or a run folder."""
    path = resolve(name_or_path)
    verify_weights(path)
    tensors, card = read_weights(path)
    space = card_space(card, str(path))
    return FrozenProxy(network_from_weights(tensors, card, str(path), space), space, card).to(device)


def export(run_or_file: str | os.PathLike, models_dir: str | os.PathLike = MODELS_DIR,
           card_updates: Mapping[str, Any] | None = None) -> Path:
    """Copy a run's best weights to `models_dir/<generator>.safetensors` with `<generator>.json` beside
    (the model card, with the weights file's SHA-256).

    The weights are loaded first, so a broken checkpoint is refused before anything is overwritten.
    `card_updates` adds fields to the model card (e.g. the figures of a fresh evaluation).
    """
    proxy = load(run_or_file)
    card = {**proxy.card, **(card_updates or {})}
    out = Path(models_dir) / f"{proxy.generator}.safetensors"
    write_weights(out, prefixed(NET_PREFIX, proxy.network.state_dict()), card)
    card_json = {**card, CARD_SHA256: sha256_file(out)}
    atomic_write_bytes(out.with_suffix(".json"), (json.dumps(card_json, indent=2) + "\n").encode())
    return out
