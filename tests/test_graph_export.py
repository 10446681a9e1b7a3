"""Export: PNG maps (8/16-bit), EXR, normal conventions, render, tiled preview, a MaterialX
document that validates, the `render` command, no half-written output on failure, stale staging
folders removed."""

import argparse
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from diffproxy import export
from diffproxy.commands import render as render_command
from diffproxy.errors import DiffproxyError, ParamError, ResolutionError
from diffproxy.export import STAGING_OWNER, convert_normal, export_material, materialx_document, remove_stale_staging
from diffproxy.graph import load_graph
from diffproxy.graph.examples import EXAMPLES_DIR
from diffproxy.images import load_exr
from diffproxy.output_folder import Writer
from graph_standins import standin_loader

mx = pytest.importorskip("MaterialX")

GRAPH = EXAMPLES_DIR / "red_brick.json"
MAPS = ("basecolor", "normal", "roughness", "metallic", "height")
WRITTEN = {f"{m}.png" for m in MAPS} | {"render.png", "tiled.png", "orm.png", "material.mtlx", "material.gltf",
                                       "graph.json"}


def png_bit_depth(path: Path) -> int:
    return (path.read_bytes())[24]                     # IHDR's bit-depth byte


def validate_materialx(path: Path) -> "mx.Document":
    doc = mx.createDocument()
    mx.readFromXmlFile(doc, str(path))
    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    doc.importLibrary(lib)
    ok, message = doc.validate()
    assert ok, message
    return doc


def test_export_writes_every_file_at_the_requested_resolution(tmp_path):
    out = tmp_path / "brick"
    files = export_material(load_graph(GRAPH), out, res=32, tile_count=3)
    assert set(files) == WRITTEN
    for name in ("basecolor", "normal", "render", "orm"):
        with Image.open(out / f"{name}.png") as im:
            assert im.mode == "RGB" and im.size == (32, 32)
    for name in ("roughness", "metallic"):
        with Image.open(out / f"{name}.png") as im:
            assert im.mode == "L" and im.size == (32, 32)
    with Image.open(out / "height.png") as im:
        assert im.mode.startswith("I") and np.asarray(im).max() > 255          # 16-bit values
    assert png_bit_depth(out / "normal.png") == 16 and png_bit_depth(out / "height.png") == 16
    with Image.open(out / "tiled.png") as im, Image.open(out / "render.png") as single:
        tiled = np.asarray(im)
        assert tiled.shape == (96, 96, 3)
        np.testing.assert_array_equal(tiled[32:64, 64:96], np.asarray(single))
    assert load_graph(out / "graph.json").to_json() == load_graph(GRAPH).to_json()
    assert not list(tmp_path.glob(".*partial"))


@pytest.mark.parametrize("convention", ["directx", "opengl"])
def test_materialx_document_loads_validates_and_references_the_maps(tmp_path, convention):
    path = tmp_path / "material.mtlx"
    path.write_bytes(materialx_document(convention, name="M_test"))
    doc = validate_materialx(path)
    files = {n.getInputValue("file") for n in doc.getNodes() if n.getCategory() == "image"}
    assert files == {f"{m}.png" for m in MAPS}
    shader = doc.getNode("surface")
    assert shader.getCategory() == "standard_surface"
    assert shader.getInput("base_color").getNodeName() == "basecolor_image"
    assert doc.getNode("M_test").getInput("surfaceshader").getNodeName() == "surface"
    assert (doc.getNode("normal_flip_y") is not None) == (convention == "directx")


def test_exported_materialx_validates_and_its_files_exist(tmp_path):
    export_material(load_graph(GRAPH), tmp_path / "out", res=16)
    doc = validate_materialx(tmp_path / "out" / "material.mtlx")
    for node in doc.getNodes():
        if node.getCategory() == "image":
            assert (tmp_path / "out" / node.getInputValue("file")).is_file()


def test_proxy_mode_export_records_the_mode(tmp_path):
    graph = load_graph(GRAPH)
    export_material(graph, tmp_path / "p", res=16, mode="proxy", proxy_loader=standin_loader(res=16))
    doc = json.loads((tmp_path / "p" / "graph.json").read_text())
    assert doc["nodes"]["bricks"]["mode"] == "proxy"
    assert graph.mode("bricks") == "real"                      # the caller's graph is left alone


def test_failed_export_leaves_nothing_half_written(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(export, "materialx_document", broken)
    with pytest.raises(OSError, match="disk full"):
        export_material(load_graph(GRAPH), tmp_path / "new", res=16)
    assert list(tmp_path.iterdir()) == []
    kept = tmp_path / "existing"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    with pytest.raises(OSError):
        export_material(load_graph(GRAPH), kept, res=16)
    assert [p.name for p in tmp_path.iterdir()] == ["existing"]
    assert [p.name for p in kept.iterdir()] == ["notes.txt"]


def test_export_into_an_existing_folder_keeps_other_files(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    export_material(load_graph(GRAPH), tmp_path, res=16)
    assert (tmp_path / "notes.txt").read_text() == "mine" and (tmp_path / "render.png").is_file()


def test_bad_export_arguments_are_clear_errors(tmp_path):
    g = load_graph(GRAPH)
    with pytest.raises(ParamError, match="tile count"):
        export_material(g, tmp_path / "a", res=16, tile_count=0)
    with pytest.raises(ResolutionError, match="resolution 4"):
        export_material(g, tmp_path / "a", res=4)
    with pytest.raises(ParamError, match="normal convention 'vulkan' is not one of directx, opengl"):
        export_material(g, tmp_path / "a", res=16, normal_convention="vulkan")
    assert not (tmp_path / "a").exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(DiffproxyError, match="is not a folder"):
        export_material(g, tmp_path / "file", res=16)


def test_render_command_writes_the_folder(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    render_command.add_arguments(parser)
    args = parser.parse_args([str(GRAPH), "--res", "16", "--tile", "2", "--mode", "real", "-o", str(tmp_path / "o")])
    assert render_command.run(args) == 0
    assert f"wrote {len(WRITTEN)} files" in capsys.readouterr().out
    with Image.open(tmp_path / "o" / "tiled.png") as im:
        assert im.size == (32, 32)
    with pytest.raises(SystemExit):
        parser.parse_args([str(GRAPH), "--device", "abacus", "-o", str(tmp_path / "x")])
    assert "invalid choice: 'abacus'" in capsys.readouterr().err


def test_cli_render_and_its_one_line_errors(tmp_path, capsys):
    from diffproxy import cli
    assert cli.main(["render", str(GRAPH), "--res", "16", "-o", str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "material.mtlx").is_file()
    bad = tmp_path / "bad.json"
    bad.write_text('{"resolution": 16, "nodes": {"a": {"type": "brick", "mode": "proxy", "seed": 12345}}, "outputs": {"height": "a"}}')
    assert cli.main(["render", str(bad), "-o", str(tmp_path / "d")], ) == 2
    err = capsys.readouterr().err
    assert "diffproxy render: error:" in err and "node 'a'" in err
    assert not (tmp_path / "d").exists()


def test_convert_normal_flips_green_only_between_conventions():
    n = np.random.default_rng(0).random((4, 5, 3)).astype(np.float32)
    dx = convert_normal(n, "opengl", "directx")
    np.testing.assert_allclose(dx[..., 1], 1.0 - n[..., 1])
    np.testing.assert_array_equal(dx[..., [0, 2]], n[..., [0, 2]])
    np.testing.assert_allclose(convert_normal(dx, "directx", "opengl"), n, atol=1e-7)
    assert convert_normal(n, "directx", "directx") is n
    with pytest.raises(ParamError, match="'sideways'"):
        convert_normal(n, "opengl", "sideways")


def decoded_normal(path: Path) -> np.ndarray:
    """A 16-bit RGB PNG's high bytes as [0, 1] floats (Pillow reads 48-bit PNG as 8-bit RGB)."""
    with Image.open(path) as im:
        return np.asarray(im, dtype=np.float32) / 255.0


def test_normal_png_is_written_in_the_requested_convention(tmp_path):
    graph = load_graph(GRAPH)
    assert graph.normal_convention == "directx"
    export_material(graph, tmp_path / "gl", res=16)                      # default: OpenGL
    export_material(graph, tmp_path / "dx", res=16, normal_convention="directx")
    gl, dx = decoded_normal(tmp_path / "gl" / "normal.png"), decoded_normal(tmp_path / "dx" / "normal.png")
    assert np.abs(gl[..., 1] - 0.5).max() > 0.01                          # the bricks' bevels tilt it
    np.testing.assert_allclose(gl[..., 1], 1.0 - dx[..., 1], atol=1.5 / 255)
    np.testing.assert_array_equal(gl[..., [0, 2]], dx[..., [0, 2]])
    np.testing.assert_array_equal(decoded_normal(tmp_path / "dx" / "normal_opengl.png"), gl)
    assert not (tmp_path / "gl" / "normal_opengl.png").exists()
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "gl" / "render.png")),
                                  np.asarray(Image.open(tmp_path / "dx" / "render.png")))   # same look


def test_exr_maps_round_trip_the_float_values(tmp_path):
    pytest.importorskip("OpenEXR")
    files = export_material(load_graph(GRAPH), tmp_path / "e", res=16, exr=True)
    assert {"height.exr", "normal.exr", "roughness.exr", "metallic.exr"} <= set(files)
    height, normal = load_exr(tmp_path / "e" / "height.exr"), load_exr(tmp_path / "e" / "normal.exr")
    assert height.dtype == np.float32 and height.shape == (16, 16) and normal.shape == (16, 16, 3)
    with Image.open(tmp_path / "e" / "height.png") as im:
        np.testing.assert_allclose(height, np.asarray(im, dtype=np.float64) / 65535, atol=0.5 / 65535 + 1e-7)
    np.testing.assert_allclose(normal, decoded_normal(tmp_path / "e" / "normal.png"), atol=1 / 255 + 1e-6)


def test_exr_without_openexr_is_one_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "OpenEXR", None)                  # import fails as if absent
    with pytest.raises(DiffproxyError, match=r"needs the OpenEXR package: pip install 'diffproxy\[export\]'"):
        export_material(load_graph(GRAPH), tmp_path / "e", res=16, exr=True)
    assert not (tmp_path / "e").exists()


def test_stale_staging_of_a_dead_process_is_removed_and_others_are_kept(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = socket.gethostname()
    stale, live, unmarked, other = (tmp_path / f".out.{k}.partial" for k in ("a1", "b2", "c3", "d4"))
    for folder, owner in ((stale, Writer(dead.pid, host)), (live, Writer(os.getpid(), host)), (unmarked, None),
                          (other, Writer(dead.pid, "elsewhere"))):
        folder.mkdir()
        (folder / "height.png").write_bytes(b"half")
        if owner:
            (folder / STAGING_OWNER).write_text(owner.line())
    (tmp_path / ".out.x.partial.keep").mkdir()
    export_material(load_graph(GRAPH), tmp_path / "out", res=16)
    assert not stale.exists()
    assert live.is_dir() and unmarked.is_dir() and other.is_dir() and (tmp_path / ".out.x.partial.keep").is_dir()
    assert remove_stale_staging(tmp_path, "out") == []


def test_staging_owner_files_in_the_old_host_pid_order_are_read_too(tmp_path):
    """Written before one `Writer` record: a dead process's folder of this host is removed, a live
    process's, another host's and an unreadable owner's are kept."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = socket.gethostname()
    owners = {"a1": f"{host} {dead.pid}\n", "b2": f"{host} {os.getpid()}\n", "c3": f"elsewhere {dead.pid}\n",
              "d4": f"{host} not-a-pid\n"}
    for key, line in owners.items():
        (tmp_path / f".out.{key}.partial").mkdir()
        (tmp_path / f".out.{key}.partial" / STAGING_OWNER).write_text(line)
    assert Writer.read(tmp_path / ".out.a1.partial" / STAGING_OWNER) == Writer(dead.pid, host)
    assert remove_stale_staging(tmp_path, "out") == [tmp_path / ".out.a1.partial"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.b2.partial", ".out.c3.partial", ".out.d4.partial"]


def test_a_staging_folder_left_by_sigkill_is_removed_by_the_next_export(tmp_path):
    code = ("import os, signal, diffproxy.export as e\n"
            "from diffproxy.graph import load_graph\n"
            "def killed(*a, **k): os.kill(os.getpid(), signal.SIGKILL)\n"
            "e.materialx_document = killed\n"
            f"e.export_material(load_graph({str(GRAPH)!r}), {str(tmp_path / 'out')!r}, res=16)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, env=_env())
    assert proc.returncode == -signal.SIGKILL
    assert len(list(tmp_path.glob(".out.*.partial"))) == 1
    export_material(load_graph(GRAPH), tmp_path / "out", res=16)
    assert list(tmp_path.glob(".out.*.partial")) == [] and (tmp_path / "out" / "material.gltf").is_file()


def _env() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(GRAPH.parent.parent)}


def test_ctrl_c_during_a_large_export_is_answered_within_two_seconds(tmp_path):
    """SIGINT while big maps are being encoded: the command answers with its one line at once and
    leaves no staging folder. (The process's exit after that line is torch's own teardown.)"""
    graph = tmp_path / "stripes.json"
    graph.write_text('{"resolution": 64, "nodes": {"s": {"type": "stripes", "mode": "real"}},'
                     ' "outputs": {"height": "s", "basecolor": "s", "roughness": "s"}}')
    code = ("import signal, sys, diffproxy.images as i\n"
            "signal.signal(signal.SIGINT, signal.default_int_handler)\n"   # as in a terminal, also under `&`
            "encode = i.encode_png\n"
            "def announced(*a, **k):\n"
            "    print('encoding', flush=True); return encode(*a, **k)\n"
            "i.encode_png = announced\n"
            "from diffproxy import cli\n"
            f"sys.exit(cli.main(['render', {str(graph)!r}, '--res', '1024', '-o', {str(tmp_path / 'big')!r}]))\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env())
    try:
        assert proc.stdout.readline() == "encoding\n"
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        ready, _, _ = select.select([proc.stderr], [], [], 10)
        answered = time.monotonic() - sent
        assert ready and proc.stderr.readline() == "diffproxy render: interrupted\n"
        assert proc.wait(timeout=30) == 130 and proc.stderr.read() == ""
    finally:
        proc.kill()
    assert answered < 2.0, f"took {answered:.1f} s to answer"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stripes.json"]


def test_materialx_that_does_not_validate_is_refused():
    from diffproxy.mtlx import validate_document
    doc = mx.createDocument()
    surface = doc.addNode("standard_surface", "surface", "surfaceshader")
    surface.addInput("base_color", "color3").setNodeName("no_such_node")
    with pytest.raises(DiffproxyError, match="does not validate"):
        validate_document(doc)


def test_render_command_options_for_convention_and_exr(tmp_path):
    parser = argparse.ArgumentParser()
    render_command.add_arguments(parser)
    args = parser.parse_args([str(GRAPH), "-o", str(tmp_path)])
    assert args.normal_convention == "opengl" and args.exr is False
    args = parser.parse_args([str(GRAPH), "-o", str(tmp_path), "--normal-convention", "directx", "--exr"])
    assert args.normal_convention == "directx" and args.exr is True
    with pytest.raises(SystemExit):
        parser.parse_args([str(GRAPH), "-o", str(tmp_path), "--normal-convention", "vulkan"])


def test_render_that_would_not_fit_is_refused_before_it_starts(tmp_path, capsys, monkeypatch):
    from diffproxy import cli
    from diffproxy.graph import memory

    monkeypatch.setattr(memory, "available_bytes", lambda device: 21 << 30)   # the 21 GiB free
    assert cli.main(["render", str(GRAPH), "--res", "8192", "-o", str(tmp_path / "big")]) == 2
    err = capsys.readouterr().err
    assert "8192x8192" in err and "needs about" in err and "21.0 GiB is free" in err
    assert not (tmp_path / "big").exists()
    assert memory.render_estimate_bytes(16, 8192, 2) > 21 << 30 > memory.render_estimate_bytes(16, 4096, 2)
    assert cli.main(["render", str(GRAPH), "--res", "16", "-o", str(tmp_path / "small")]) == 0
