"""Output folders: only the project's own files are ever removed or overwritten; one writer at a time."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from diffproxy import output_folder
from diffproxy.cli import main
from diffproxy.errors import DiffproxyError
from diffproxy.images import atomic_write_bytes, ensure_writable_dir
from diffproxy.search import RunDir
from diffproxy.output_folder import LOCK, MANIFEST, OutputFolderError, Writer, open_folder

GRAPH = "red_brick"
KEY = {"graph": "g", "target": "t" * 64, "method": "match", "preset": "p", "seed": 0}


def _run_with_files(path: Path, key=KEY, force=False, resume=False) -> RunDir:
    """A run folder as the optimiser leaves it: state, a checkpoint, a stage graph folder, outputs."""
    run = RunDir(path, key, resume=resume, force=force)
    run.checkpoint("stage1").write_bytes(b"weights")   # written by safetensors, not via images: recorded below
    run.folder.record([run.path / "checkpoints" / "stage1.safetensors"])
    atomic_write_bytes(run.path / "renders" / "final.png", b"png")
    run.set(status="complete")
    run.close()
    return run


def _mine(root: Path) -> None:
    (root / "notes.txt").write_text("mine")
    (root / "photos").mkdir(exist_ok=True)
    (root / "photos" / "a.jpg").write_text("mine too")


def test_force_removes_only_what_the_project_wrote(tmp_path):
    out = tmp_path / "run"
    _run_with_files(out)
    _mine(out)
    (out / "renders" / "mine.png").write_text("a user's file inside a project folder")
    run = RunDir(out, KEY, resume=False, force=True)
    run.close()
    assert (out / "notes.txt").read_text() == "mine" and (out / "photos" / "a.jpg").is_file()
    assert (out / "renders" / "mine.png").is_file()                      # kept, so its folder is kept too
    assert not (out / "run.json").exists() and not (out / "renders" / "final.png").exists()
    assert not (out / "checkpoints").exists()                             # the project's, now empty: removed
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "notes.txt", "photos", "renders"])


def test_force_in_the_working_directory_keeps_it_and_its_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _mine(tmp_path)
    with pytest.raises(DiffproxyError, match="not written by diffproxy.*notes.txt"):
        RunDir(".", KEY, resume=False, force=False)
    _run_with_files(Path("."), force=True)
    _run_with_files(Path("."), force=True)                               # again: its own files replaced
    assert Path.cwd() == tmp_path and (tmp_path / "notes.txt").is_file() and (tmp_path / "photos" / "a.jpg").is_file()
    assert (tmp_path / "run.json").is_file()


def test_a_file_the_project_did_not_write_is_never_overwritten(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "graph.json").write_text("the user's graph")
    run = RunDir(out, KEY, resume=False, force=True)
    with pytest.raises(OutputFolderError, match="refusing to overwrite.*graph.json"):
        atomic_write_bytes(out / "graph.json", b"{}")
    run.close()
    assert (out / "graph.json").read_text() == "the user's graph"


def test_output_of_another_command_is_refused_without_force(tmp_path):
    out = tmp_path / "o"
    assert main(["render", str(GRAPH), "--res", "16", "-o", str(out)]) == 0
    with pytest.raises(DiffproxyError, match="output of `diffproxy render`"):
        RunDir(out, KEY, resume=False, force=False)


def test_render_refuses_a_run_folder_and_a_foreign_one(tmp_path, capsys):
    run = tmp_path / "run"
    _run_with_files(run)
    atomic_write_bytes(run / "graph.json", b'{"optimised": true}')
    RunDir(run, KEY, resume=True, force=False).close()
    assert main(["render", str(GRAPH), "--res", "16", "-o", str(run)]) == 2
    err = capsys.readouterr().err
    assert "output of `diffproxy optimize`" in err and len(err.strip().splitlines()) == 1
    assert json.loads((run / "graph.json").read_text()) == {"optimised": True}
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "graph.json").write_text("mine")
    assert main(["render", str(GRAPH), "--res", "16", "-o", str(foreign)]) == 2
    assert "did not write" in capsys.readouterr().err
    assert main(["render", str(GRAPH), "--res", "16", "-o", str(foreign), "--force"]) == 2   # would overwrite
    assert "refusing to overwrite" in capsys.readouterr().err and (foreign / "graph.json").read_text() == "mine"
    (foreign / "graph.json").rename(foreign / "my_graph.json")
    assert main(["render", str(GRAPH), "--res", "16", "-o", str(foreign), "--force"]) == 0
    assert (foreign / "my_graph.json").read_text() == "mine" and (foreign / "render.png").is_file()
    fresh = tmp_path / "fresh"
    assert main(["render", str(GRAPH), "--res", "16", "-o", str(fresh)]) == 0
    assert main(["render", str(GRAPH), "--res", "16", "-o", str(fresh)]) == 0        # its own render: replaced


def test_second_writer_is_refused_and_a_dead_writers_lock_is_taken_over(tmp_path):
    out = tmp_path / "o"
    here = socket.gethostname()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        out.mkdir()
        (out / LOCK).write_text(Writer(sleeper.pid, here).line())
        with pytest.raises(OutputFolderError, match=f"in use by another diffproxy process \\(pid {sleeper.pid}\\)"):
            open_folder(out, "render")
    finally:
        sleeper.kill()
        sleeper.wait()
    (out / LOCK).write_text(Writer(sleeper.pid, "elsewhere").line())   # dead here, but its pid is another host's
    with pytest.raises(OutputFolderError, match=f"pid {sleeper.pid} on host elsewhere.*remove '.*{LOCK}'"):
        open_folder(out, "render")
    (out / LOCK).write_text(Writer(sleeper.pid, here).line())
    with open_folder(out, "render") as folder:               # the pid is dead now: its lock is stale
        assert Writer.read(out / LOCK) == Writer(os.getpid(), here) and folder.is_empty()
    assert not (out / LOCK).exists()


def test_folders_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(["render", str(GRAPH), "--res", "16", "-o", str(tmp_path / "r")]) == 0
        with open_folder(tmp_path / "f", "optimize"):
            ensure_writable_dir(tmp_path / "f" / "sub")
    finally:
        os.umask(old)
    for p in (tmp_path / "r", tmp_path / "f", tmp_path / "f" / "sub"):
        assert p.stat().st_mode & 0o777 == 0o755, p
    assert (tmp_path / "r" / "render.png").stat().st_mode & 0o777 == 0o644


def test_a_file_where_a_folder_is_expected_and_the_reverse(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputFolderError, match="is a file; a folder is expected"):
        open_folder(tmp_path / "file", "render")
    with pytest.raises(DiffproxyError, match="is a folder; a file name is expected"):
        atomic_write_bytes(tmp_path, b"x")
    assert output_folder.owner_of(tmp_path / "file") is None


def test_an_edited_manifest_or_a_link_never_leads_outside_the_folder(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("keep")
    out = tmp_path / "run"
    _run_with_files(out)
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["files"] += ["../outside/keep.txt", "link/keep.txt"]
    (out / MANIFEST).write_text(json.dumps(manifest))
    (out / "link").symlink_to(outside)
    RunDir(out, KEY, resume=False, force=True).close()
    assert (outside / "keep.txt").read_text() == "keep" and not (out / "run.json").exists()


def test_safe_name_keeps_portable_names_and_never_names_a_parent():
    from diffproxy.output_folder import safe_name

    assert safe_name("red_brick", "graph") == "red_brick" and safe_name("a.b-c_d", "x") == "a.b-c_d"
    assert safe_name("brick photo (2)--red brick", "item") == "brick_photo_2_--red_brick"
    assert safe_name("ü/..\\x", "item") == "_.._x"          # separators and non-ASCII become '_'
    assert [safe_name(n, "graph") for n in ("", ".", "..")] == ["graph"] * 3


def test_other_owner_names_another_commands_output_only(tmp_path):
    with open_folder(tmp_path / "f", "render") as folder:
        assert folder.other_owner() is None                               # a new folder: no one's
        atomic_write_bytes(folder.path / "basecolor.png", b"png")
        folder.claim()
    with open_folder(tmp_path / "f", "render") as folder:
        assert folder.other_owner() is None                               # its own output
    with open_folder(tmp_path / "f", "optimize") as folder:
        assert folder.other_owner() == "render"
        folder.clear()
    with open_folder(tmp_path / "f", "optimize") as folder:
        assert folder.other_owner() is None                               # cleared: nothing of render's left
