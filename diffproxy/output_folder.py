"""Output folders the project writes: a manifest of its own files, one writer at a time, safe `--force`.

Why: `--force` and reruns must never delete or overwrite what diffproxy did not write. An open
`OutputFolder` holds a lock file (a second writer is refused; the lock of a dead process is taken
over) and a manifest naming every file and subfolder the project wrote there. `images` consults
the open folders before every write, so each file is recorded (atomically, before it appears) and a
file the project did not write is never overwritten. `clear()` removes the recorded files and the
recorded subfolders left empty, nothing else: never the folder itself, never unrelated files.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

from .errors import DiffproxyError

MANIFEST = ".diffproxy-files.json"
LOCK = ".diffproxy.lock"
OWN = frozenset((MANIFEST, LOCK))

_OPEN: list["OutputFolder"] = []


class OutputFolderError(DiffproxyError):
    """An output folder is a file, in use by another process, or holds files the project did not write."""


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[str]:
    """The one atomic file write: a temporary file name beside `path` to write to, given the
    permissions of the umask and renamed into place when the block ends without error (removed
    otherwise), so readers never see half a file. (`images.atomic_path` adds the manifest record.)"""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())   # mkstemp makes 0600
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_atomically(path: Path, data: bytes) -> None:
    """Write `data` to `path` through `atomic_path`."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def folder_mode() -> int:
    """The mode a new folder gets under the current umask (`tempfile.mkdtemp` makes 0700 ones)."""
    return 0o777 & ~_umask()


def process_alive(pid: int) -> bool:
    """Whether process `pid` runs on this machine (one of another user counts as running)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass(frozen=True)
class Writer:
    """The process writing a folder, as its lock (and an export's staging folder) records it: a
    pid means something only on its own host, so another host's record is never judged stale."""

    pid: int
    host: str

    @classmethod
    def this_process(cls) -> "Writer":
        return cls(os.getpid(), socket.gethostname())

    @classmethod
    def read(cls, path: Path) -> "Writer | None":
        """The writer recorded in `path` ("pid host"; or "host pid", as export's staging owner files
        were written before this record), or None when it is missing or unreadable. A record whose
        both words are numbers is read as "pid host", the order written now."""
        try:
            first, second = path.read_text().split()
            return cls(int(first), second) if first.isdigit() else cls(int(second), first)
        except (OSError, ValueError):
            return None

    def line(self) -> str:
        return f"{self.pid} {self.host}\n"

    def is_this_process(self) -> bool:
        return self == Writer.this_process()

    @property
    def local(self) -> bool:
        """Whether the writer runs (or ran) on this host."""
        return self.host == socket.gethostname()

    def gone(self) -> bool:
        """Whether the writer no longer runs: only a process of this host can be known to be gone."""
        return self.local and not process_alive(self.pid)


class OutputFolder:
    """One command's hold on its output folder (see the module docstring). Use `open_folder`."""

    def __init__(self, path: Path, kind: str, created: bool = False) -> None:
        self.path = path
        self.kind = kind
        self.created = created              # this command made the folder (so it may remove it, if left empty)
        self._root = path.resolve()
        self.owner: str | None = None       # the command that wrote the folder before, if any
        self.files: set[str] = set()
        self.dirs: set[str] = set()
        self._read_manifest()

    # -- what is there ------------------------------------------------------------------------
    def _read_manifest(self) -> None:
        path = self.path / MANIFEST
        if not path.exists():
            return
        try:
            data = json.loads(path.read_text())
            self.owner = str(data["owner"])
            self.files, self.dirs = set(map(str, data["files"])), set(map(str, data["dirs"]))
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise OutputFolderError(f"output folder '{self.path}' has an unreadable {MANIFEST} ({e}); "
                                    f"choose another folder") from None

    def _write_manifest(self) -> None:
        data = {"owner": self.owner or self.kind, "files": sorted(self.files), "dirs": sorted(self.dirs)}
        write_atomically(self.path / MANIFEST, (json.dumps(data, indent=1) + "\n").encode())

    def foreign(self) -> list[str]:
        """Top-level entries the project did not write (its manifest and lock aside)."""
        ours = {p.split("/")[0] for p in self.files | self.dirs} | OWN
        return sorted(e.name for e in os.scandir(self.path) if e.name not in ours and not _own_temporary(e.name, ours))

    def describe_foreign(self) -> str:
        """The first few foreign entries, for a message."""
        foreign = self.foreign()
        return ", ".join(foreign[:3]) + (", …" if len(foreign) > 3 else "")

    def other_owner(self) -> str | None:
        """The command whose output the folder holds when that is another command than this one
        (it recorded files under another kind), else None: each command refuses such a folder."""
        return self.owner if self.files and self.owner != self.kind else None

    def is_empty(self) -> bool:
        """Nothing in the folder but (possibly) its manifest and lock."""
        return not any(e.name not in OWN for e in os.scandir(self.path))

    # -- writing ------------------------------------------------------------------------------
    def _relative(self, path: Path) -> str | None:
        try:
            rel = Path(os.path.abspath(path)).resolve().relative_to(self._root)
        except ValueError:
            return None
        return None if rel == Path(".") else rel.as_posix()

    def _inside(self, path: Path) -> bool:
        """Whether `path` (its folder resolved through any links) lies under the root: an edited
        manifest or a link never leads `clear()` outside the folder."""
        return self._relative(path.parent) is not None or path.parent.resolve() == self._root

    def before_write(self, path: Path, rel: str) -> None:
        """Record `rel` before it is written; refuse to replace a file the project did not write."""
        if rel in self.files:
            return
        if os.path.lexists(path):
            raise OutputFolderError(f"refusing to overwrite '{path}': diffproxy did not write it "
                                    f"(move it away or choose another output folder)")
        self.files.add(rel)
        self._write_manifest()

    def before_mkdir(self, path: Path, rel: str) -> None:
        """Record every folder about to be created under the root."""
        new = [rel]
        parent = Path(rel).parent
        while parent != Path(".") and not (self.path / parent).exists():
            new.append(parent.as_posix())
            parent = parent.parent
        self.dirs.update(new)
        self._write_manifest()

    def record(self, paths: Iterable[Path], dirs: Iterable[Path] = ()) -> None:
        """Record files (and folders) that were moved into the folder, or written by another process
        or library, rather than written through `images`."""
        rels = {r for r in (self._relative(Path(p)) for p in paths) if r is not None}
        drels = {r for r in (self._relative(Path(p)) for p in dirs) if r is not None}
        if not (rels <= self.files and drels <= self.dirs):
            self.files |= rels
            self.dirs |= drels
            self._write_manifest()

    def forget(self, path: Path) -> None:
        """Drop the records of `path` and everything under it (the project removed them)."""
        rel = self._relative(Path(path))
        if rel is None:
            return
        def gone(r: str) -> bool:
            return r == rel or r.startswith(rel + "/")
        files, dirs = {r for r in self.files if not gone(r)}, {r for r in self.dirs if not gone(r)}
        if (files, dirs) != (self.files, self.dirs):
            self.files, self.dirs = files, dirs
            self._write_manifest()

    def check_free(self, names: Iterable[str]) -> None:
        """Refuse before any work when one of `names` (relative paths) exists but is not the project's."""
        for name in names:
            if name not in self.files and os.path.lexists(self.path / name):
                raise OutputFolderError(f"refusing to overwrite '{self.path / name}': diffproxy did not write "
                                        f"it (move it away or choose another output folder)")

    def clear(self) -> None:
        """Delete what the project wrote here (recorded files, then recorded folders left empty)."""
        for rel in sorted(self.files):
            p = self.path / rel
            if not self._inside(p):
                continue
            if p.is_file() or p.is_symlink():
                p.unlink()
        for rel in sorted(self.dirs, key=lambda r: -r.count("/")):
            if not self._inside(self.path / rel):
                continue
            try:
                (self.path / rel).rmdir()
            except OSError:      # missing, or it holds files the project did not write: kept
                pass
        self.files, self.dirs, self.owner = set(), set(), self.kind
        self._write_manifest()

    def claim(self) -> None:
        """Make the folder this command's (after `clear()` or when it held no project files)."""
        self.owner = self.kind
        self._write_manifest()

    # -- lifetime -----------------------------------------------------------------------------
    def _lock(self) -> None:
        lock = self.path / LOCK
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            except FileExistsError:
                holder = Writer.read(lock)
                if holder is not None and not holder.is_this_process() and not holder.gone():
                    remote = not holder.local
                    where = f" on host {holder.host}" if remote else ""
                    advice = f", or remove '{lock}' if that process no longer runs," if remote else ""
                    raise OutputFolderError(f"output folder '{self.path}' is in use by another diffproxy "
                                            f"process (pid {holder.pid}{where}); wait for it to finish{advice} "
                                            f"or use another folder") from None
                lock.unlink(missing_ok=True)   # a dead writer's lock, an unreadable one or our own: taken over
                continue
            with os.fdopen(fd, "w") as f:
                f.write(Writer.this_process().line())
            return
        raise OutputFolderError(f"cannot take the lock '{lock}'")

    def close(self) -> None:
        """Release the lock; the manifest stays for the next run. A folder this command created and
        left without a file (it failed before writing any) is removed, so a failure leaves nothing."""
        if self in _OPEN:
            _OPEN.remove(self)
            (self.path / LOCK).unlink(missing_ok=True)
            if self.created and not self.files and self.is_empty():
                (self.path / MANIFEST).unlink(missing_ok=True)
                try:
                    self.path.rmdir()
                except OSError:
                    pass

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def _own_temporary(name: str, ours: set[str]) -> bool:
    """A temporary or staging entry beside one of ours (`.name.*.tmp`, `.name.*.partial`)."""
    return name.startswith(".") and name.endswith((".tmp", ".partial")) and name[1:].split(".")[0] in {
        o.split(".")[0] for o in ours}


def safe_name(name: str, fallback: str) -> str:
    """`name` as one folder or file name on every platform: each run of characters other than ASCII
    letters, digits, '.', '_' and '-' becomes '_'; `fallback` if nothing but dots is left (no '.'
    or '..' that would name the parent folder)."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", name)
    return cleaned if cleaned.strip(".") else fallback


def check_folder_path(path: str | os.PathLike) -> Path:
    """Refuse a path that names an existing file (called before any slow work, and on opening)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputFolderError(f"output '{p}' exists and is a file; a folder is expected here")
    return p


def open_folder(path: str | os.PathLike, kind: str) -> OutputFolder:
    """Create (permissions from the umask) and lock `path` for command `kind`; a file there is refused."""
    p = check_folder_path(path)
    created = not p.exists()
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputFolderError(f"cannot create output folder '{p}': {e.strerror}") from None
    if not os.access(p, os.W_OK):
        raise OutputFolderError(f"output folder '{p}' is not writable")
    folder = OutputFolder(p, kind, created)
    folder._lock()
    _OPEN.append(folder)
    return folder


def owner_of(path: str | os.PathLike) -> tuple[OutputFolder, str] | None:
    """The open output folder `path` lies in (innermost) and its relative name there."""
    for folder in reversed(_OPEN):
        rel = folder._relative(Path(path))
        if rel is not None:
            return folder, rel
    return None


def _staged(rel: str) -> bool:
    """`rel` lies in a hidden staging folder (`.name.*.partial`, the exporter's): its files are moved
    into place and recorded there (`OutputFolder.record`), so they are not recorded under this name."""
    return any(part.startswith(".") and part.endswith(".partial") for part in Path(rel).parts[:-1])


def before_write(path: str | os.PathLike) -> None:
    """Called by `images` before a file appears: records it, or refuses a foreign one."""
    hit = owner_of(path)
    if hit is not None and Path(hit[1]).name not in OWN and not _staged(hit[1]):
        hit[0].before_write(Path(path), hit[1])


def before_mkdir(path: str | os.PathLike) -> None:
    """Called by `images` before a folder is created under an open output folder."""
    if not Path(path).exists():
        hit = owner_of(path)
        if hit is not None:
            hit[0].before_mkdir(Path(path), hit[1])


def record(paths: Iterable[str | os.PathLike], dirs: Iterable[str | os.PathLike] = ()) -> None:
    """Record files and folders written other than through `images` (renamed into place, written by
    a library or a worker process) in the open output folder each lies in, if any: one manifest
    write per folder, not one per path."""
    grouped: dict[int, tuple[OutputFolder, list[Path], list[Path]]] = {}
    for items, slot in ((paths, 1), (dirs, 2)):
        for path in items:
            hit = owner_of(path)
            if hit is not None:
                grouped.setdefault(id(hit[0]), (hit[0], [], []))[slot].append(Path(path))
    for folder, files, folders in grouped.values():
        folder.record(files, folders)


def forget(path: str | os.PathLike) -> None:
    """Drop the records of `path` (and what lies under it) after the project removed it."""
    hit = owner_of(path)
    if hit is not None:
        hit[0].forget(Path(path))
