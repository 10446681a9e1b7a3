"""Finding, downloading and checking torchvision-format VGG19 ImageNet weights.

Resolution order: an explicit path → $DIFFPROXY_VGG19_WEIGHTS → the torch hub cache → a download
through `torch.hub` when the network answers. Files are read without unpickling code (`.pth` with
`weights_only=True`, or `.safetensors`), and a dict whose keys or shapes are not torchvision's
VGG19 trunk is refused with the culprit named, never half-loaded.
"""

from __future__ import annotations

import os
import socket
import sys
import threading
from pathlib import Path
from typing import Mapping
from urllib.parse import urlparse
from urllib.request import getproxies

import torch
from torch import Tensor

from ..errors import CheckpointError
from .vgg19 import feature_shapes

ENV_VAR = "DIFFPROXY_VGG19_WEIGHTS"
IMAGENET_URL = "https://download.pytorch.org/models/vgg19-dcbb9e9d.pth"
HUB_FILENAME = "vgg19-dcbb9e9d.pth"
PROBE_TIMEOUT_S = 3.0

_unreachable = False  # set after one failed probe, so an offline process pays the timeout once


def hub_cache_path() -> Path:
    """Where `torch.hub` keeps (and a download leaves) the torchvision VGG19 weights."""
    return Path(torch.hub.get_dir()) / "checkpoints" / HUB_FILENAME


def locate_weights(path: str | os.PathLike | None = None) -> Path | None:
    """The weights file to use, or None when none is configured or cached.

    A path the user named (argument or environment variable) must exist: a typo is an error, not
    a silent fall back to other weights.
    """
    for given, origin in ((path, "the weights argument"), (os.environ.get(ENV_VAR) or None, f"${ENV_VAR}")):
        if given is not None:
            p = Path(given).expanduser()
            if not p.is_file():
                raise CheckpointError(f"VGG19 weights file '{p}' (from {origin}) does not exist")
            return p
    cached = hub_cache_path()
    return cached if cached.is_file() else None


def _reachable(url: str, timeout: float = PROBE_TIMEOUT_S) -> bool:
    """Whether a TCP connection to the URL's host (or the HTTPS proxy) opens within `timeout`.

    Run in a daemon thread so that a hanging DNS lookup cannot stall the caller either.
    """
    proxy = urlparse(getproxies().get("https", "")) if getproxies().get("https") else None
    target = (proxy.hostname, proxy.port or 80) if proxy else (urlparse(url).hostname, 443)
    result: list[bool] = []

    def probe() -> None:
        try:
            socket.create_connection(target, timeout=timeout).close()
            result.append(True)
        except OSError:
            result.append(False)

    thread = threading.Thread(target=probe, daemon=True)
    thread.start()
    thread.join(timeout)
    return bool(result and result[0])


def download_weights(url: str = IMAGENET_URL) -> dict[str, Tensor] | None:
    """Download into the hub cache and return the state dict, or None when offline or failed."""
    global _unreachable
    if _unreachable or not _reachable(url):
        _unreachable = True
        return None
    try:
        return torch.hub.load_state_dict_from_url(url, progress=False, check_hash=True, weights_only=True)
    except Exception as e:  # network, hash or disk failure: the caller falls back
        print(f"diffproxy: note: downloading VGG19 weights from {url} failed: {e}", file=sys.stderr)
        return None


def read_state_dict(path: str | os.PathLike) -> dict[str, Tensor]:
    """Tensors of a `.safetensors` or `.pth` file, loaded without executing pickled code."""
    path = Path(path)
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path), device="cpu")
        else:
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # any reader failure means an unusable file
        raise CheckpointError(f"cannot read VGG19 weights '{path}': {type(e).__name__}: {e}") from None
    if not isinstance(state, Mapping) or not all(isinstance(v, Tensor) for v in state.values()):
        raise CheckpointError(f"VGG19 weights '{path}' is not a state dict of tensors")
    return dict(state)


def _first(keys: list[str], n: int = 3) -> str:
    return ", ".join(keys[:n]) + (f" and {len(keys) - n} more" if len(keys) > n else "")


def vgg19_trunk_state(state: Mapping[str, Tensor], source: str) -> dict[str, Tensor]:
    """The `features.*` entries of a torchvision VGG19 state dict, checked key by key.

    The classifier entries of a full torchvision dict are ignored; anything else that does not
    match the trunk's keys and shapes is a `CheckpointError` naming `source` and the key.
    """
    expected = feature_shapes()
    trunk = {k: v for k, v in state.items() if k.startswith("features.")}
    unexpected = sorted(set(trunk) - set(expected))
    missing = [k for k in expected if k not in trunk]
    if missing or unexpected:
        found = [f"missing {_first(missing)}"] if missing else []
        found += [f"unexpected {_first(unexpected)}"] if unexpected else []
        raise CheckpointError(f"{source} is not a torchvision VGG19 state dict ({'; '.join(found)}); "
                              "expected the keys features.0.weight … features.34.bias")
    for key, shape in expected.items():
        if tuple(trunk[key].shape) != shape:
            raise CheckpointError(f"{source}: '{key}' has shape {tuple(trunk[key].shape)}, VGG19 expects {shape}")
        if not trunk[key].is_floating_point():
            raise CheckpointError(f"{source}: '{key}' holds {trunk[key].dtype}, not floating-point weights")
    return {k: trunk[k].float() for k in expected}
