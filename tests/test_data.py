"""Sharded datasets: writing, reading back, resuming, merging shard subsets, errors, on-the-fly mode."""

import argparse
import json
import pickle
import shutil
import socket
from itertools import islice
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from diffproxy import cli, generators
from diffproxy.commands import dataset_index
from diffproxy.data import OnlineDataset, ShardDataset, index_dataset, read_manifest, write_dataset
from diffproxy.data import online
from diffproxy.data import shard as shard_module
from diffproxy.data.sampling import sample_shard
from diffproxy.errors import DatasetError, DiffproxyError
from diffproxy.output_folder import LOCK, MANIFEST, OWN, OutputFolderError, Writer

GEN = "scratches"  # fast, and owned by the same module set as these tests
RES = 32
SMALL = dict(generator=GEN, num_images=10, res=RES, seed=3, sample_seed=7, shard_size=4, progress=False)


def files(root: Path) -> dict[str, tuple[int, int]]:
    """Every file name in `root` with its (inode, mtime): a file rewritten by rename changes both.
    The output folder's own manifest and lock are left out."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in sorted(root.iterdir()) if p.name not in OWN}


def shard_files(index: int) -> list[str]:
    return [f"shard-{index:05d}.{kind}" for kind in ("images.npy", "params.npy", "json")]


@pytest.fixture(scope="module")
def full(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("full")
    write_dataset(root, **SMALL)
    return root


def test_shards_read_back_equal_the_generator(full):
    manifest = json.loads((full / "manifest.json").read_text())
    assert manifest["complete"] and manifest["num_shards"] == 3 and manifest["images_written"] == 10
    assert [s["count"] for s in manifest["shards"]] == [4, 4, 2]
    assert manifest["seed"] == 3 and manifest["sample_seed"] == 7 and manifest["res"] == RES

    images = np.load(full / "shard-00001.images.npy", mmap_mode="r")
    params = np.load(full / "shard-00001.params.npy", mmap_mode="r")
    assert isinstance(images, np.memmap) and images.dtype == np.uint8 and images.shape == (4, RES, RES)
    assert params.dtype == np.float32 and params.shape == (4, len(generators.get(GEN).space))

    ds = ShardDataset(full)
    gen = generators.get(GEN)
    assert (len(ds), ds.generator, ds.seed, ds.res) == (10, GEN, 3, RES)
    assert ds.space.fingerprint() == gen.space.fingerprint()
    expected = [p for i in range(3) for p in sample_shard(gen.space, 7, i, [4, 4, 2][i], "artist")]
    for i in (0, 5, 9):
        theta, image = ds[i]
        assert theta.dtype == torch.float32 and theta.shape == (len(gen.space),)
        assert image.dtype == torch.float32 and image.shape == (1, RES, RES)
        assert 0 <= theta.min() and theta.max() <= 1
        np.testing.assert_allclose(theta.numpy(), gen.space.normalize(expected[i]), atol=1e-6)
        np.testing.assert_allclose(image[0].numpy(), gen.render(expected[i], RES, seed=3), atol=0.5 / 255 + 1e-6)
    assert not any(name.startswith(".") for name in files(full))  # no temporaries left behind


def test_pickled_dataset_reopens_its_memory_maps(full):
    ds = ShardDataset(full)
    copy = pickle.loads(pickle.dumps(ds))
    assert len(pickle.dumps(ds)) < 50_000  # the maps are not copied into the pickle
    for a, b in zip(ds[7], copy[7]):
        torch.testing.assert_close(a, b)


def test_resume_rewrites_only_the_incomplete_shard(full, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(full, root)
    before = files(root)
    (root / "shard-00001.json").unlink()  # shard 1 now counts as not written
    write_dataset(root, **SMALL)
    after = files(root)
    assert after.keys() == before.keys()
    for name in after:
        assert (after[name] != before[name]) == (name in shard_files(1) or name == "manifest.json"), name
    for name in shard_files(1)[:2]:
        np.testing.assert_array_equal(np.load(root / name), np.load(full / name))


def test_interrupted_run_leaves_complete_shards_only_and_resumes(tmp_path, monkeypatch):
    gen = generators.get(GEN)
    real = type(gen).render_batch
    calls = []

    def fail_on_second_shard(self, params, res, seed=0):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, params, res, seed)

    monkeypatch.setattr(type(gen), "render_batch", fail_on_second_shard)
    with pytest.raises(KeyboardInterrupt):
        write_dataset(tmp_path, **SMALL)
    assert sorted(files(tmp_path)) == sorted(shard_files(0) + ["manifest.json"])
    assert read_manifest(tmp_path)[2]["complete"] is False
    monkeypatch.setattr(type(gen), "render_batch", real)
    (tmp_path / ".shard-00001.images.npy.x.tmp").write_bytes(b"left by a killed run")
    kept = files(tmp_path)["shard-00000.images.npy"]
    manifest = write_dataset(tmp_path, **SMALL)
    assert manifest["complete"] and files(tmp_path)["shard-00000.images.npy"] == kept
    assert not any(name.startswith(".") for name in files(tmp_path))


def test_shard_subsets_merge_into_the_full_dataset(full, tmp_path):
    args = ["dataset", GEN, "-n", "10", "--res", str(RES), "--generator-seed", "3", "--seed", "7",
            "--shard-size", "4", "--workers", "1", "--quiet"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli.main(args + ["-o", str(a), "--shards", "0:2"]) == 0
    assert cli.main(args + ["-o", str(b), "--shards", "2:"]) == 0
    assert read_manifest(a)[2]["complete"] is False
    for name in shard_files(2):
        shutil.copy(b / name, a / name)
    assert dataset_index.run(argparse.Namespace(folder=str(a))) == 0
    assert json.loads((a / "manifest.json").read_text()) == json.loads((full / "manifest.json").read_text())
    for i in range(3):
        for name in shard_files(i)[:2]:
            np.testing.assert_array_equal(np.load(a / name), np.load(full / name))


def test_two_workers_write_the_same_shards(full, tmp_path):
    write_dataset(tmp_path, **{**SMALL, "workers": 2})
    for i in range(3):
        for name in shard_files(i):
            assert (tmp_path / name).read_bytes() == (full / name).read_bytes(), name
    recorded = json.loads((tmp_path / MANIFEST).read_text())   # written by the workers, recorded all the same
    assert recorded["owner"] == "dataset" and not (tmp_path / LOCK).exists()
    assert sorted(recorded["files"]) == sorted(["manifest.json", *(n for i in range(3) for n in shard_files(i))])


def test_a_file_diffproxy_did_not_write_refuses_the_dataset_folder(full, tmp_path, capsys):
    root = tmp_path / "ds"
    root.mkdir()
    (root / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match=r"holds files diffproxy did not write \(notes.txt\)"):
        write_dataset(root, **SMALL)
    assert sorted(p.name for p in root.iterdir()) == ["notes.txt"] and (root / "notes.txt").read_text() == "mine"
    shutil.copytree(full, tmp_path / "done")            # beside a complete dataset: refused too, nothing touched
    (tmp_path / "done" / "notes.txt").write_text("mine")
    before = files(tmp_path / "done")
    args = ["dataset", GEN, "-n", "10", "--res", str(RES), "--generator-seed", "3", "--seed", "7",
            "--shard-size", "4", "--workers", "1", "--quiet", "-o", str(tmp_path / "done")]
    assert cli.main(args) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0 and files(tmp_path / "done") == before
    with pytest.raises(DatasetError, match="did not write"):
        index_dataset(tmp_path / "done")


def test_dataset_written_before_manifests_resumes_and_its_files_are_recorded(full, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(full, root)
    (root / MANIFEST).unlink()                         # as a dataset written before the manifest existed
    (root / "shard-00002.json").unlink()
    write_dataset(root, **SMALL)
    assert set(json.loads((root / MANIFEST).read_text())["files"]) == {
        "manifest.json", *(n for i in range(3) for n in shard_files(i))}
    assert read_manifest(root)[2]["complete"]


def test_a_second_writer_is_refused_and_a_dead_writers_lock_is_taken_over(full, tmp_path):
    import subprocess
    import sys

    root = tmp_path / "ds"
    shutil.copytree(full, root)
    (root / "shard-00001.json").unlink()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (root / LOCK).write_text(Writer(sleeper.pid, socket.gethostname()).line())
        with pytest.raises(OutputFolderError, match=f"in use by another diffproxy process \\(pid {sleeper.pid}\\)"):
            write_dataset(root, **SMALL)
        with pytest.raises(OutputFolderError, match="in use"):
            index_dataset(root)
        assert not (root / "shard-00001.json").exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    assert write_dataset(root, **SMALL)["complete"]     # the lock's process is dead: taken over
    assert not (root / LOCK).exists()


def test_another_commands_output_folder_is_refused(tmp_path):
    from diffproxy.output_folder import open_folder

    with open_folder(tmp_path / "r", "render") as folder:
        folder.claim()
        (tmp_path / "r" / "graph.json").write_text("{}")
        folder.record([tmp_path / "r" / "graph.json"])
    with pytest.raises(DatasetError, match="holds the output of `diffproxy render`"):
        write_dataset(tmp_path / "r", **SMALL)
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == [MANIFEST, "graph.json"]


@pytest.mark.parametrize("change, field", [
    ({"res": 64}, "res"), ({"seed": 4}, "seed"), ({"sample_seed": 8}, "sample_seed"),
    ({"prior": "uniform"}, "prior"), ({"shard_size": 5}, "shard_size"), ({"num_images": 12}, "num_images"),
])
def test_a_folder_of_another_dataset_is_refused(full, tmp_path, change, field):
    shutil.copytree(full, tmp_path / "ds")
    before = files(tmp_path / "ds")
    with pytest.raises(DatasetError, match=rf"manifest.json' belongs to another dataset: its {field} is"):
        write_dataset(tmp_path / "ds", **{**SMALL, **change})
    assert files(tmp_path / "ds") == before


@pytest.mark.parametrize("field, value", [("generator", "brick"), ("fingerprint", "0123456789abcdef")])
def test_foreign_generator_or_fingerprint_is_refused(full, tmp_path, field, value):
    root = tmp_path / "ds"
    shutil.copytree(full, root)
    record = json.loads((root / "shard-00002.json").read_text())
    (root / "shard-00002.json").write_text(json.dumps({**record, field: value}))
    with pytest.raises(DatasetError, match=rf"shard-00002.json' belongs to another dataset: its {field}"):
        write_dataset(root, **SMALL)
    with pytest.raises(DatasetError, match=rf"shard-00002.json' belongs to another dataset: its {field}"):
        ShardDataset(root)
    with pytest.raises(DatasetError, match=rf"shard-00002.json' belongs to another dataset: its {field}"):
        index_dataset(root)


def test_corrupt_or_missing_shard_files_are_named(full, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(full, root)
    data = (root / "shard-00001.images.npy").read_bytes()
    (root / "shard-00001.images.npy").write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="shard-00001.images.npy"):
        ShardDataset(root)
    (root / "shard-00001.images.npy").unlink()
    with pytest.raises(DatasetError, match="shard-00001.images.npy"):
        ShardDataset(root)
    (root / "shard-00000.json").write_text("{not json")
    with pytest.raises(DatasetError, match="shard-00000.json"):
        index_dataset(root)
    (root / "manifest.json").unlink()
    with pytest.raises(DatasetError, match="manifest.json' does not exist.*dataset-index"):
        ShardDataset(root)


def test_a_shard_with_flipped_bytes_is_refused_before_it_joins_a_manifest(full, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(full, root)
    data = bytearray((root / "shard-00001.images.npy").read_bytes())
    data[-3] ^= 0xFF                           # one pixel: the file still parses, with the recorded shape
    (root / "shard-00001.images.npy").write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="shard-00001.images.npy' is corrupt: its SHA-256 differs"):
        index_dataset(root)
    manifest = json.loads((root / "manifest.json").read_text())
    assert all(len(s["images_sha256"]) == len(s["params_sha256"]) == 64 for s in manifest["shards"])
    (root / "manifest.json").unlink()          # as if the shard had been copied in: the writer checks it
    with pytest.raises(DatasetError, match="shard-00001.images.npy' is corrupt"):
        write_dataset(root, **SMALL)


def test_only_shards_entering_a_manifest_are_hashed(full, tmp_path, monkeypatch):
    root = tmp_path / "ds"
    shutil.copytree(full, root)
    hashed = []
    sha256_file = shard_module.sha256_file
    monkeypatch.setattr(shard_module, "sha256_file", lambda path: hashed.append(path.name) or sha256_file(path))
    ShardDataset(root)                                 # training start: the manifest's shards are trusted
    write_dataset(root, **SMALL)                       # a rerun: every shard listed already
    assert hashed == []
    index_dataset(root)                                # the explicit check hashes every file
    assert sorted(hashed) == sorted(p.name for p in root.glob("shard-*.npy")) and len(hashed) == 6
    hashed.clear()
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["shards"] = [s for s in manifest["shards"] if s["index"] != 2]
    (root / "manifest.json").write_text(json.dumps(manifest))
    write_dataset(root, **SMALL)                       # shard 2 joins the manifest: checked first
    assert sorted(hashed) == ["shard-00002.images.npy", "shard-00002.params.npy"]


def test_bad_arguments_and_unwritable_folder_are_clear_errors(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(DiffproxyError, match="cannot create output folder"):
        write_dataset(blocker / "ds", **SMALL)
    with pytest.raises(DatasetError, match="shard range 2:9"):
        write_dataset(tmp_path / "ds", **SMALL, shards=(2, 9))
    with pytest.raises(DatasetError, match="number of images"):
        write_dataset(tmp_path / "ds", **{**SMALL, "num_images": 0})
    assert cli.main(["dataset", GEN, "-n", "4", "-o", str(tmp_path / "x"), "--shards", "one"]) == 2
    assert cli.main(["dataset", "nope", "-n", "4", "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["diffproxy dataset: error: --shards expects START:STOP (e.g. 0:10), got 'one'",
                   "diffproxy dataset: error: unknown generator 'nope' (known: " + ", ".join(generators.names()) + ")"]
    assert not (tmp_path / "x").exists() and not (tmp_path / "ds").exists()


def test_online_dataset_streams_normalised_params_and_generator_images(monkeypatch):
    ds = OnlineDataset(GEN, RES, seed=2, sample_seed=5)
    gen = generators.get(GEN)
    assert (ds.generator, ds.res, ds.seed) == (GEN, RES, 2) and ds.space is gen.space
    items = list(islice(iter(ds), online.CHUNK + 2))
    params = sample_shard(gen.space, 5, 0, online.CHUNK, "artist") + sample_shard(gen.space, 5, 1, online.CHUNK, "artist")
    for k in (0, online.CHUNK + 1):
        theta, image = items[k]
        assert theta.dtype == torch.float32 and 0 <= theta.min() and theta.max() <= 1
        assert image.shape == (1, RES, RES) and image.dtype == torch.float32
        np.testing.assert_allclose(image[0].numpy(), gen.render(params[k], RES, seed=2), atol=1e-6)
        np.testing.assert_allclose(theta.numpy(), gen.space.normalize(params[k]), atol=1e-6)
    again = next(iter(ds))
    torch.testing.assert_close(again[1], items[0][1])
    # DataLoader worker 1 of 2 starts at chunk 1, so workers never repeat each other
    monkeypatch.setattr(online, "get_worker_info", lambda: SimpleNamespace(id=1, num_workers=2))
    torch.testing.assert_close(next(iter(ds))[1], items[online.CHUNK][1])
