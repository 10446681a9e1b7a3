"""Export: PNG maps (8/16-bit), render, tiled preview, a MaterialX document that validates, the
`render` command, and no half-written output on failure."""

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from diffproxy import export
from diffproxy.commands import render as render_command
from diffproxy.errors import DiffproxyError, ParamError, ResolutionError
from diffproxy.export import export_material, materialx_document
from diffproxy.graph import load_graph
from graph_standins import standin_loader

mx = pytest.importorskip("MaterialX")

GRAPH = Path(__file__).resolve().parent.parent / "graphs" / "red_brick.json"
MAPS = ("basecolor", "normal", "roughness", "metallic", "height")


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
    assert set(files) == {f"{m}.png" for m in MAPS} | {"render.png", "tiled.png", "material.mtlx", "graph.json"}
    for name in ("basecolor", "normal", "render"):
        with Image.open(out / f"{name}.png") as im:
            assert im.mode == "RGB" and im.size == (32, 32)
    for name in ("roughness", "metallic"):
        with Image.open(out / f"{name}.png") as im:
            assert im.mode == "L" and im.size == (32, 32)
    with Image.open(out / "height.png") as im:
        assert im.mode.startswith("I") and np.asarray(im).max() > 255          # 16-bit values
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
    (tmp_path / "file").write_text("")
    with pytest.raises(DiffproxyError, match="is not a folder"):
        export_material(g, tmp_path / "file", res=16)


def test_render_command_writes_the_folder(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    render_command.add_arguments(parser)
    args = parser.parse_args([str(GRAPH), "--res", "16", "--tile", "2", "--mode", "real", "-o", str(tmp_path / "o")])
    assert render_command.run(args) == 0
    assert "wrote 9 files" in capsys.readouterr().out
    with Image.open(tmp_path / "o" / "tiled.png") as im:
        assert im.size == (32, 32)
    from diffproxy import cli
    assert cli.main(["render", str(GRAPH), "--device", "abacus", "-o", str(tmp_path / "x")]) == 2
    assert "unknown device 'abacus'" in capsys.readouterr().err and not (tmp_path / "x").exists()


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
