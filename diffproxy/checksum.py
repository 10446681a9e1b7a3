"""SHA-256 of files, so inputs and shipped artefacts are identified by content, not by path."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Iterable

CHUNK = 1 << 20


def sha256_file(path: str | os.PathLike) -> str:
    """The hex SHA-256 of a file's bytes, read in chunks (large shards never sit in memory whole)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def sha256_files(paths: Iterable[str | os.PathLike]) -> str:
    """One SHA-256 over several files: each file's name and digest, in the given order."""
    digest = hashlib.sha256()
    for p in paths:
        digest.update(f"{Path(p).name}\0{sha256_file(p)}\n".encode())
    return digest.hexdigest()
